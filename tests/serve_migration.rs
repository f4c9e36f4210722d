//! Jobs queued by the previous schema (version 3: the spec only) are validated once when the service
//! opens the database: a valid one gets its resolved value and runs from it; one that no longer
//! validates is failed with the reason.

mod common;

use vapo_synth::pipeline::spec::JobSpec;
use vapo_synth::pipeline::ValidSpec;
use vapo_synth::service::store::{JobState, Store, MIGRATIONS};
use vapo_synth::service::Service;

fn version_3_database(path: &std::path::Path, specs: &[&str]) {
    let c = rusqlite::Connection::open(path).unwrap();
    for sql in &MIGRATIONS[..3] {
        c.execute_batch(sql).unwrap();
    }
    c.pragma_update(None, "user_version", 3).unwrap();
    for (i, spec) in specs.iter().enumerate() {
        c.execute(
            "INSERT INTO jobs (id, seq, spec, state, images_total, shards_total, created_unix, \
             updated_unix) VALUES (?1, ?2, ?3, 'queued', 4, 1, 0, 0)",
            rusqlite::params![format!("j{i}"), i as i64 + 1, spec],
        )
        .unwrap();
    }
}

#[test]
fn jobs_queued_by_schema_3_are_resolved_or_failed_at_open() {
    let tmp = tempfile::tempdir().unwrap();
    let data = tmp.path().join("data");
    std::fs::create_dir_all(&data).unwrap();
    let valid = JobSpec::from_json(
        br#"{"objects": [{"builtin": "mug"}], "camera": {"preset": "ycbv"}, "counts": {"images": 4}}"#,
    )
    .unwrap();
    let canonical = serde_json::to_string(&valid).unwrap();
    // Stored by an older binary: it parses, but a later bound refuses it (no images).
    let stale = canonical.replace("\"images\":4", "\"images\":0");
    assert_ne!(stale, canonical);
    version_3_database(&data.join("vapo.sqlite"), &[&canonical, &stale]);

    let service = Service::open(common::server::small_service_config(data.clone())).unwrap();
    let failed = service.job("j1").unwrap();
    assert_eq!(failed.state, JobState::Failed);
    assert!(
        failed.error.as_deref().unwrap().contains("counts.images"),
        "{:?}",
        failed.error
    );
    assert_eq!(service.job("j0").unwrap().state, JobState::Queued);
    drop(service);

    let store = Store::open(&data.join("vapo.sqlite")).unwrap();
    assert_eq!(store.schema_version().unwrap(), MIGRATIONS.len() as i64);
    let job = store.job("j0").unwrap().unwrap();
    let resolved = job.resolved.expect("resolved at open");
    let run = ValidSpec::from_stored(&job.spec, &resolved).unwrap();
    // The worker's value is what submit would have built, and the stored spec (what job.json and
    // the manifests hash) is unchanged.
    assert_eq!(
        run,
        ValidSpec::new(valid, std::path::Path::new(".")).unwrap()
    );
    assert_eq!(job.spec, canonical);
    assert_eq!(run.camera().fx, 1066.778);
}
