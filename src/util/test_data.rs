//! Where unit tests find the shared test data (`$VAPO_TEST_DATA`, else `../shared/data` beside the
//! crate), as `tests/common`'s `test_data` does for the integration tests.

use std::path::PathBuf;

/// `relative` inside the test data, if it is there; prints that `test` is skipped otherwise.
pub(crate) fn test_data_path(test: &str, relative: &str) -> Option<PathBuf> {
    let data = std::env::var_os("VAPO_TEST_DATA")
        .map(PathBuf::from)
        .unwrap_or_else(|| concat!(env!("CARGO_MANIFEST_DIR"), "/../shared/data").into());
    let path = data.join(relative);
    if path.exists() {
        Some(path)
    } else {
        eprintln!("SKIP {test}: no {} (set VAPO_TEST_DATA)", path.display());
        None
    }
}
