//! The store's schema: [`MIGRATIONS`], applied in order at open (`PRAGMA user_version` counts them), each
//! in its own transaction, so a database of any earlier version is brought up to date.

use super::{e, StoreError};
use rusqlite::Connection;

/// Schema migrations; entry i takes the database from version i to i + 1.
pub const MIGRATIONS: &[&str] = &[
    // 1: jobs and their complete shards.
    "CREATE TABLE jobs (
        id TEXT PRIMARY KEY,
        seq INTEGER NOT NULL UNIQUE,
        spec TEXT NOT NULL,
        state TEXT NOT NULL,
        images_total INTEGER NOT NULL,
        images_done INTEGER NOT NULL DEFAULT 0,
        shards_total INTEGER NOT NULL,
        shards_done INTEGER NOT NULL DEFAULT 0,
        adapter TEXT,
        error TEXT,
        render_seconds REAL NOT NULL DEFAULT 0,
        created_unix INTEGER NOT NULL,
        updated_unix INTEGER NOT NULL
    );
    CREATE INDEX jobs_by_state ON jobs (state, seq);
    CREATE TABLE shards (
        job_id TEXT NOT NULL REFERENCES jobs (id),
        n INTEGER NOT NULL,
        name TEXT NOT NULL,
        size INTEGER NOT NULL,
        sha256 TEXT NOT NULL,
        PRIMARY KEY (job_id, n)
    );",
    // 2: uploaded objects (content-addressed; files under DATA/objects/{id}/).
    "CREATE TABLE objects (
        id TEXT PRIMARY KEY,
        mesh TEXT NOT NULL,
        files INTEGER NOT NULL,
        size INTEGER NOT NULL,
        created_unix INTEGER NOT NULL
    );",
    // 3: crash accounting and each shard's image count. `attempts` counts consecutive runs that ended the
    // process without completing a new shard; `shards_at_start` is `shards_done` when the current run
    // started; `shards.images` undoes a shard's count when it is rendered again.
    "ALTER TABLE jobs ADD COLUMN attempts INTEGER NOT NULL DEFAULT 0;
     ALTER TABLE jobs ADD COLUMN shards_at_start INTEGER NOT NULL DEFAULT 0;
     ALTER TABLE shards ADD COLUMN images INTEGER NOT NULL DEFAULT 0;",
    // 4: what validation resolved at submit (`ValidSpec::resolved_json`), so the worker runs the
    // validated value. Jobs queued by version 3 have NULL until `Service::open` resolves them.
    "ALTER TABLE jobs ADD COLUMN resolved TEXT;",
];

/// Brings the database `shown` up to date; a database from a newer binary is refused.
pub(super) fn migrate(conn: &mut Connection, shown: &str) -> Result<(), StoreError> {
    let version: i64 = conn
        .query_row("PRAGMA user_version", [], |r| r.get(0))
        .map_err(e(shown))?;
    if version as usize > MIGRATIONS.len() {
        return Err(StoreError::NewerSchema {
            path: shown.to_string(),
            found: version,
            known: MIGRATIONS.len(),
        });
    }
    for (i, sql) in MIGRATIONS.iter().enumerate().skip(version as usize) {
        let tx = conn.transaction().map_err(e(shown))?;
        tx.execute_batch(sql).map_err(e(shown))?;
        tx.pragma_update(None, "user_version", (i + 1) as i64)
            .map_err(e(shown))?;
        tx.commit().map_err(e(shown))?;
    }
    Ok(())
}
