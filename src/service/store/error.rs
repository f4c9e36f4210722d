//! The store's error.

/// A failure of the job store: which operation, and SQLite's error.
#[derive(Debug, thiserror::Error)]
pub enum StoreError {
    #[error("job store: {what}: {error}")]
    Sqlite {
        what: String,
        error: rusqlite::Error,
    },
    #[error("job store: {path}: schema version {found} is newer than this binary knows ({known}); use a newer vapo-synth")]
    NewerSchema {
        path: String,
        found: i64,
        known: usize,
    },
    #[error("job store: inserted job vanished")]
    InsertedJobVanished,
}
