//! The service's persistent state (DESIGN section 10): jobs and their complete shards in SQLite
//! (`DATA/vapo.sqlite`, rusqlite with the bundled library), outputs on disk under `DATA/jobs/{id}/`.
//! The schema is versioned with `PRAGMA user_version`; [`migrations::MIGRATIONS`] are applied in order at open, each
//! in its own transaction, so a database of any earlier version is brought up to date.

use rusqlite::{params, Connection, OptionalExtension};
use std::path::Path;

mod error;
mod migrations;
mod records;

pub use error::StoreError;
#[cfg(test)]
pub(crate) use migrations::MIGRATIONS;
pub use records::{JobRecord, JobState, ShardRecord, StartOutcome, MAX_CRASHED_ATTEMPTS};

pub(super) fn e(what: &str) -> impl Fn(rusqlite::Error) -> StoreError + '_ {
    move |error| StoreError::Sqlite {
        what: what.to_string(),
        error,
    }
}

fn now_unix() -> i64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map(|d| d.as_secs() as i64)
        .unwrap_or(0)
}

/// The job store.
pub struct Store {
    conn: Connection,
}

const JOB_COLUMNS: &str =
    "id, seq, spec, state, images_total, images_done, shards_total, shards_done, \
     adapter, error, render_seconds, created_unix, updated_unix, resolved";

fn job_from_row(r: &rusqlite::Row) -> rusqlite::Result<JobRecord> {
    Ok(JobRecord {
        id: r.get(0)?,
        seq: r.get(1)?,
        spec: r.get(2)?,
        state: JobState::parse(&r.get::<_, String>(3)?),
        images_total: r.get::<_, i64>(4)? as u64,
        images_done: r.get::<_, i64>(5)? as u64,
        shards_total: r.get::<_, i64>(6)? as u64,
        shards_done: r.get::<_, i64>(7)? as u64,
        adapter: r.get(8)?,
        error: r.get(9)?,
        render_seconds: r.get(10)?,
        created_unix: r.get(11)?,
        updated_unix: r.get(12)?,
        resolved: r.get(13)?,
    })
}

impl Store {
    /// Opens (or creates) the database at `path` and applies pending migrations.
    pub fn open(path: &Path) -> Result<Store, StoreError> {
        let shown = path.display().to_string();
        let mut conn = Connection::open(path).map_err(e(&shown))?;
        conn.busy_timeout(std::time::Duration::from_secs(10))
            .map_err(e(&shown))?;
        conn.pragma_update(None, "journal_mode", "WAL")
            .map_err(e(&shown))?;
        migrations::migrate(&mut conn, &shown)?;
        Ok(Store { conn })
    }

    /// The schema version of the open database.
    pub fn schema_version(&self) -> Result<i64, StoreError> {
        self.conn
            .query_row("PRAGMA user_version", [], |r| r.get(0))
            .map_err(e("schema version"))
    }

    /// Adds a queued job; returns its record. The id is derived from the spec and submission order.
    pub fn insert_job(
        &self,
        spec_json: &str,
        resolved_json: &str,
        images: u64,
        shards: u64,
    ) -> Result<JobRecord, StoreError> {
        let seq: i64 = self
            .conn
            .query_row("SELECT COALESCE(MAX(seq), 0) + 1 FROM jobs", [], |r| {
                r.get(0)
            })
            .map_err(e("next job"))?;
        let now = now_unix();
        let digest = crate::objects::source::sha256_hex(
            format!("{seq}\n{now}\n{}\n{spec_json}", std::process::id()).as_bytes(),
        );
        let id = format!("j{seq:06}-{}", &digest[..8]);
        self.conn
            .execute(
                "INSERT INTO jobs (id, seq, spec, resolved, state, images_total, shards_total, \
                 created_unix, updated_unix) VALUES (?1, ?2, ?3, ?4, 'queued', ?5, ?6, ?7, ?7)",
                params![
                    id,
                    seq,
                    spec_json,
                    resolved_json,
                    images as i64,
                    shards as i64,
                    now
                ],
            )
            .map_err(e("inserting a job"))?;
        self.job(&id)?.ok_or(StoreError::InsertedJobVanished)
    }

    pub fn job(&self, id: &str) -> Result<Option<JobRecord>, StoreError> {
        self.conn
            .query_row(
                &format!("SELECT {JOB_COLUMNS} FROM jobs WHERE id = ?1"),
                [id],
                job_from_row,
            )
            .optional()
            .map_err(e("reading a job"))
    }

    /// Jobs in submission order, `limit` from the one after sequence number `after`; their `spec` is left
    /// empty (a listing never reads whole specs).
    pub fn jobs(&self, after: i64, limit: u32) -> Result<Vec<JobRecord>, StoreError> {
        let mut st = self
            .conn
            .prepare(&format!(
                "SELECT {} FROM jobs WHERE seq > ?1 ORDER BY seq LIMIT ?2",
                JOB_COLUMNS.replace("spec,", "'' AS spec,")
            ))
            .map_err(e("listing jobs"))?;
        let rows = st
            .query_map(params![after, limit], job_from_row)
            .map_err(e("listing jobs"))?;
        rows.collect::<Result<_, _>>().map_err(e("listing jobs"))
    }

    /// Queued or running jobs without a resolved value (queued by schema version 3 or older).
    pub fn unresolved_jobs(&self) -> Result<Vec<JobRecord>, StoreError> {
        let mut st = self
            .conn
            .prepare(&format!(
                "SELECT {JOB_COLUMNS} FROM jobs WHERE state IN ('queued', 'running') \
                 AND resolved IS NULL ORDER BY seq"
            ))
            .map_err(e("listing jobs to migrate"))?;
        let rows = st
            .query_map([], job_from_row)
            .map_err(e("listing jobs to migrate"))?;
        rows.collect::<Result<_, _>>()
            .map_err(e("listing jobs to migrate"))
    }

    /// Fails a queued or running job that can no longer run (it does not validate after a migration).
    pub fn fail_active(&self, id: &str, error: &str) -> Result<(), StoreError> {
        self.conn
            .execute(
                "UPDATE jobs SET state = 'failed', error = ?2, updated_unix = ?3 \
                 WHERE id = ?1 AND state IN ('queued', 'running')",
                params![id, error, now_unix()],
            )
            .map_err(e("failing a job"))?;
        Ok(())
    }

    /// Records what validation resolved for a job queued by an earlier schema.
    pub fn set_resolved(&self, id: &str, resolved_json: &str) -> Result<(), StoreError> {
        self.conn
            .execute(
                "UPDATE jobs SET resolved = ?2 WHERE id = ?1",
                params![id, resolved_json],
            )
            .map_err(e("migrating a job"))?;
        Ok(())
    }

    /// The oldest job that is queued or was running (a restart resumes it).
    pub fn next_runnable(&self) -> Result<Option<JobRecord>, StoreError> {
        self.conn
            .query_row(
                &format!(
                    "SELECT {JOB_COLUMNS} FROM jobs WHERE state IN ('queued', 'running') \
                     ORDER BY seq LIMIT 1"
                ),
                [],
                job_from_row,
            )
            .optional()
            .map_err(e("next job"))
    }

    /// Sets a job's state unconditionally, for tests; the service uses the guarded transitions
    /// [`Store::start`], [`Store::finish`], [`Store::requeue`] and [`Store::cancel`].
    #[cfg(test)]
    pub fn set_state(
        &self,
        id: &str,
        state: JobState,
        error: Option<&str>,
    ) -> Result<(), StoreError> {
        self.conn
            .execute(
                "UPDATE jobs SET state = ?2, error = ?3, updated_unix = ?4 WHERE id = ?1",
                params![id, state.name(), error, now_unix()],
            )
            .map(|_| ())
            .map_err(e("updating a job"))
    }

    /// Starts a run of a queued job, or of one found `running` (its last run ended the process). A run
    /// that ended the process without completing a new shard counts one attempt; after
    /// [`MAX_CRASHED_ATTEMPTS`] the job is failed instead of started. Each case is one statement guarded
    /// by the current state, so a job cancelled meanwhile is never started.
    pub fn start(&self, id: &str) -> Result<StartOutcome, StoreError> {
        let now = now_unix();
        let failed = self
            .conn
            .execute(
                "UPDATE jobs SET state = 'failed', updated_unix = ?2, error = ?3 \
                 WHERE id = ?1 AND state = 'running' AND shards_done <= shards_at_start \
                 AND attempts + 1 >= ?4",
                params![
                    id,
                    now,
                    format!(
                        "the server stopped {MAX_CRASHED_ATTEMPTS} times in a row while running this \
                         job without completing a new shard (a crash, an out-of-memory kill or a \
                         SIGKILL); it is not retried"
                    ),
                    MAX_CRASHED_ATTEMPTS
                ],
            )
            .map_err(e("starting a job"))?;
        if failed > 0 {
            return Ok(StartOutcome::FailedAfterCrashes);
        }
        let started = self
            .conn
            .execute(
                "UPDATE jobs SET \
                   attempts = CASE WHEN state = 'running' AND shards_done <= shards_at_start \
                              THEN attempts + 1 ELSE 0 END, \
                   state = 'running', shards_at_start = shards_done, updated_unix = ?2 \
                 WHERE id = ?1 AND state IN ('queued', 'running')",
                params![id, now],
            )
            .map_err(e("starting a job"))?;
        Ok(if started > 0 {
            StartOutcome::Started
        } else {
            StartOutcome::NotRunnable
        })
    }

    /// Puts a running job back in the queue (a graceful shutdown: not an attempt).
    pub fn requeue(&self, id: &str) -> Result<(), StoreError> {
        self.conn
            .execute(
                "UPDATE jobs SET state = 'queued', attempts = 0, updated_unix = ?2 \
                 WHERE id = ?1 AND state = 'running'",
                params![id, now_unix()],
            )
            .map(|_| ())
            .map_err(e("requeueing a job"))
    }

    /// The consecutive crashed attempts recorded for a job.
    pub fn attempts(&self, id: &str) -> Result<i64, StoreError> {
        self.conn
            .query_row("SELECT attempts FROM jobs WHERE id = ?1", [id], |r| {
                r.get(0)
            })
            .map_err(e("reading a job"))
    }

    /// Removes a shard's record before it is rendered again (its counts go with it).
    pub fn remove_shard(&self, id: &str, n: u64) -> Result<(), StoreError> {
        let tx = self.conn.unchecked_transaction().map_err(e("shard"))?;
        let images: Option<i64> = tx
            .query_row(
                "SELECT images FROM shards WHERE job_id = ?1 AND n = ?2",
                params![id, n as i64],
                |r| r.get(0),
            )
            .optional()
            .map_err(e("removing a shard"))?;
        if let Some(images) = images {
            tx.execute(
                "DELETE FROM shards WHERE job_id = ?1 AND n = ?2",
                params![id, n as i64],
            )
            .map_err(e("removing a shard"))?;
            tx.execute(
                "UPDATE jobs SET shards_done = MAX(shards_done - 1, 0), \
                 shards_at_start = MIN(shards_at_start, MAX(shards_done - 1, 0)), \
                 images_done = MAX(images_done - ?2, 0), updated_unix = ?3 WHERE id = ?1",
                params![id, images, now_unix()],
            )
            .map_err(e("removing a shard"))?;
        }
        tx.commit().map_err(e("removing a shard"))
    }

    /// Deletes a job that is no longer active and its shard records; returns false when it is active or
    /// absent.
    pub fn delete_job(&self, id: &str) -> Result<bool, StoreError> {
        let tx = self
            .conn
            .unchecked_transaction()
            .map_err(e("deleting a job"))?;
        // Shards first (they refer to the job), only when the job is finished.
        tx.execute(
            "DELETE FROM shards WHERE job_id = ?1 AND EXISTS (SELECT 1 FROM jobs WHERE id = ?1 \
             AND state IN ('done', 'failed', 'cancelled'))",
            [id],
        )
        .map_err(e("deleting a job"))?;
        let n = tx
            .execute(
                "DELETE FROM jobs WHERE id = ?1 AND state IN ('done', 'failed', 'cancelled')",
                [id],
            )
            .map_err(e("deleting a job"))?;
        tx.commit().map_err(e("deleting a job"))?;
        Ok(n > 0)
    }

    /// Whether a queued or running job's spec names uploaded object `object`.
    pub fn object_in_use(&self, object: &str) -> Result<bool, StoreError> {
        self.conn
            .query_row(
                "SELECT COUNT(*) FROM jobs WHERE state IN ('queued', 'running') AND instr(spec, ?1) > 0",
                [format!("\"{object}\"")],
                |r| r.get::<_, i64>(0),
            )
            .map(|n| n > 0)
            .map_err(e("reading jobs"))
    }

    /// Forgets an uploaded object's record; returns whether it existed.
    pub fn delete_object(&self, id: &str) -> Result<bool, StoreError> {
        self.conn
            .execute("DELETE FROM objects WHERE id = ?1", [id])
            .map(|n| n > 0)
            .map_err(e("deleting an object"))
    }

    /// Ends a running job (done or failed); a job cancelled meanwhile stays cancelled.
    pub fn finish(&self, id: &str, state: JobState, error: Option<&str>) -> Result<(), StoreError> {
        self.conn
            .execute(
                "UPDATE jobs SET state = ?2, error = ?3, updated_unix = ?4 \
                 WHERE id = ?1 AND state = 'running'",
                params![id, state.name(), error, now_unix()],
            )
            .map(|_| ())
            .map_err(e("finishing a job"))
    }

    /// Cancels an active job; returns false when it had already finished.
    pub fn cancel(&self, id: &str) -> Result<bool, StoreError> {
        let n = self
            .conn
            .execute(
                "UPDATE jobs SET state = 'cancelled', updated_unix = ?2 \
                 WHERE id = ?1 AND state IN ('queued', 'running')",
                params![id, now_unix()],
            )
            .map_err(e("cancelling a job"))?;
        Ok(n > 0)
    }

    pub fn set_adapter(&self, id: &str, adapter: &str) -> Result<(), StoreError> {
        self.conn
            .execute(
                "UPDATE jobs SET adapter = ?2 WHERE id = ?1",
                params![id, adapter],
            )
            .map(|_| ())
            .map_err(e("updating a job"))
    }

    /// Records a complete shard (idempotent) and the job's counts.
    pub fn add_shard(&self, id: &str, shard: &ShardRecord, images: u64) -> Result<(), StoreError> {
        let tx = self.conn.unchecked_transaction().map_err(e("shard"))?;
        let added = tx
            .execute(
                "INSERT OR IGNORE INTO shards (job_id, n, name, size, sha256, images) \
                 VALUES (?1, ?2, ?3, ?4, ?5, ?6)",
                params![
                    id,
                    shard.n as i64,
                    shard.name,
                    shard.size as i64,
                    shard.sha256,
                    images as i64
                ],
            )
            .map_err(e("recording a shard"))?;
        if added == 0 {
            // Recorded before: the file it describes is the one on disk now.
            tx.execute(
                "UPDATE shards SET name = ?3, size = ?4, sha256 = ?5 WHERE job_id = ?1 AND n = ?2",
                params![
                    id,
                    shard.n as i64,
                    shard.name,
                    shard.size as i64,
                    shard.sha256
                ],
            )
            .map_err(e("recording a shard"))?;
        }
        if added > 0 {
            tx.execute(
                "UPDATE jobs SET shards_done = shards_done + 1, images_done = images_done + ?2, \
                 updated_unix = ?3 WHERE id = ?1",
                params![id, images as i64, now_unix()],
            )
            .map_err(e("recording a shard"))?;
        }
        tx.commit().map_err(e("recording a shard"))
    }

    pub fn add_render_seconds(&self, id: &str, seconds: f64) -> Result<(), StoreError> {
        self.conn
            .execute(
                "UPDATE jobs SET render_seconds = render_seconds + ?2 WHERE id = ?1",
                params![id, seconds],
            )
            .map(|_| ())
            .map_err(e("updating a job"))
    }

    pub fn shards(&self, id: &str) -> Result<Vec<ShardRecord>, StoreError> {
        let mut st = self
            .conn
            .prepare("SELECT n, name, size, sha256 FROM shards WHERE job_id = ?1 ORDER BY n")
            .map_err(e("listing shards"))?;
        let rows = st
            .query_map([id], |r| {
                Ok(ShardRecord {
                    n: r.get::<_, i64>(0)? as u64,
                    name: r.get(1)?,
                    size: r.get::<_, i64>(2)? as u64,
                    sha256: r.get(3)?,
                })
            })
            .map_err(e("listing shards"))?;
        rows.collect::<Result<_, _>>().map_err(e("listing shards"))
    }

    /// Records an uploaded object (idempotent: the id is its content).
    pub fn add_object(
        &self,
        id: &str,
        mesh: &str,
        files: u64,
        size: u64,
    ) -> Result<(), StoreError> {
        self.conn
            .execute(
                "INSERT OR IGNORE INTO objects (id, mesh, files, size, created_unix) \
                 VALUES (?1, ?2, ?3, ?4, ?5)",
                params![id, mesh, files as i64, size as i64, now_unix()],
            )
            .map(|_| ())
            .map_err(e("recording an object"))
    }

    /// Whether an uploaded object is recorded.
    pub fn has_object(&self, id: &str) -> Result<bool, StoreError> {
        self.conn
            .query_row("SELECT COUNT(*) FROM objects WHERE id = ?1", [id], |r| {
                r.get::<_, i64>(0)
            })
            .map(|n| n > 0)
            .map_err(e("reading an object"))
    }

    /// Jobs per state, for `/metrics`.
    pub fn counts_by_state(&self) -> Result<Vec<(JobState, u64)>, StoreError> {
        JobState::ALL
            .into_iter()
            .map(|s| {
                self.conn
                    .query_row(
                        "SELECT COUNT(*) FROM jobs WHERE state = ?1",
                        [s.name()],
                        |r| r.get::<_, i64>(0),
                    )
                    .map(|n| (s, n as u64))
                    .map_err(e("counting jobs"))
            })
            .collect()
    }

    /// Images rendered and render seconds over all jobs, for `/metrics`.
    pub fn totals(&self) -> Result<(u64, f64), StoreError> {
        self.conn
            .query_row(
                "SELECT COALESCE(SUM(images_done), 0), COALESCE(SUM(render_seconds), 0) FROM jobs",
                [],
                |r| Ok((r.get::<_, i64>(0)? as u64, r.get::<_, f64>(1)?)),
            )
            .map_err(e("totals"))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn jobs_and_shards_persist_across_reopening_and_a_restart_resumes_running_jobs() {
        let dir = tempfile::tempdir().unwrap();
        let db = dir.path().join("vapo.sqlite");
        let (a, b) = {
            let s = Store::open(&db).unwrap();
            assert_eq!(s.schema_version().unwrap(), MIGRATIONS.len() as i64);
            let a = s.insert_job("{\"a\":1}", "{}", 10, 2).unwrap();
            let b = s.insert_job("{\"b\":2}", "{}", 5, 1).unwrap();
            assert_eq!(a.state, JobState::Queued);
            assert!(a.seq < b.seq);
            s.set_state(&a.id, JobState::Running, None).unwrap();
            let shard = ShardRecord {
                n: 0,
                name: "shard-000000.tar".into(),
                size: 1024,
                sha256: "ab".into(),
            };
            s.add_shard(&a.id, &shard, 5).unwrap();
            s.add_shard(&a.id, &shard, 5).unwrap(); // idempotent
            (a.id, b.id)
        };
        let s = Store::open(&db).unwrap();
        let ja = s.job(&a).unwrap().unwrap();
        assert_eq!(
            (ja.state, ja.shards_done, ja.images_done),
            (JobState::Running, 1, 5)
        );
        assert_eq!(s.shards(&a).unwrap().len(), 1);
        // The running job comes first again, then the queued one; cancelled jobs do not run.
        assert_eq!(s.next_runnable().unwrap().unwrap().id, a);
        s.set_state(&a, JobState::Done, None).unwrap();
        assert_eq!(s.next_runnable().unwrap().unwrap().id, b);
        s.set_state(&b, JobState::Running, None).unwrap();
        assert!(s.cancel(&b).unwrap());
        assert!(!s.cancel(&b).unwrap());
        // A run that ends after the cancel does not undo it.
        s.finish(&b, JobState::Done, None).unwrap();
        assert_eq!(s.job(&b).unwrap().unwrap().state, JobState::Cancelled);
        assert!(s.next_runnable().unwrap().is_none());
        let page = s.jobs(0, 1).unwrap();
        assert_eq!(page.len(), 1);
        assert_eq!(s.jobs(page[0].seq, 10).unwrap()[0].id, b);
        let counts = s.counts_by_state().unwrap();
        assert!(
            counts.contains(&(JobState::Done, 1)) && counts.contains(&(JobState::Cancelled, 1))
        );
    }

    #[test]
    fn crashed_runs_count_attempts_progress_resets_them_and_cancel_beats_start() {
        let dir = tempfile::tempdir().unwrap();
        let s = Store::open(&dir.path().join("vapo.sqlite")).unwrap();
        let shard = |n: u64| ShardRecord {
            n,
            name: format!("shard-{n:06}.tar"),
            size: 10 + n,
            sha256: format!("{n:064}"),
        };
        let a = s.insert_job("{}", "{}", 10, 5).unwrap().id;
        assert_eq!(s.start(&a).unwrap(), StartOutcome::Started);
        // The process dies; the next start finds it running without progress: one attempt.
        assert_eq!(s.start(&a).unwrap(), StartOutcome::Started);
        assert_eq!(s.attempts(&a).unwrap(), 1);
        // This run completes a shard before dying: progress resets the count.
        s.add_shard(&a, &shard(0), 2).unwrap();
        assert_eq!(s.start(&a).unwrap(), StartOutcome::Started);
        assert_eq!(s.attempts(&a).unwrap(), 0);
        assert_eq!(s.start(&a).unwrap(), StartOutcome::Started);
        assert_eq!(s.start(&a).unwrap(), StartOutcome::FailedAfterCrashes);
        let j = s.job(&a).unwrap().unwrap();
        assert_eq!(j.state, JobState::Failed);
        assert!(j.error.unwrap().contains("stopped 2 times"));
        // A graceful stop requeues without counting.
        let b = s.insert_job("{}", "{}", 10, 5).unwrap().id;
        s.start(&b).unwrap();
        s.requeue(&b).unwrap();
        assert_eq!(s.job(&b).unwrap().unwrap().state, JobState::Queued);
        assert_eq!(s.start(&b).unwrap(), StartOutcome::Started);
        assert_eq!(s.attempts(&b).unwrap(), 0);
        // Cancelled before the pick-up: never started.
        let c = s.insert_job("{}", "{}", 10, 5).unwrap().id;
        assert!(s.cancel(&c).unwrap());
        assert_eq!(s.start(&c).unwrap(), StartOutcome::NotRunnable);
        assert_eq!(s.job(&c).unwrap().unwrap().state, JobState::Cancelled);
        // A re-rendered shard: its record goes, then comes back with the new file's size and hash.
        s.add_shard(&b, &shard(1), 2).unwrap();
        s.remove_shard(&b, 1).unwrap();
        let jb = s.job(&b).unwrap().unwrap();
        assert_eq!((jb.shards_done, jb.images_done), (0, 0));
        assert!(s.shards(&b).unwrap().is_empty());
        let mut newer = shard(1);
        newer.size = 99;
        s.add_shard(&b, &newer, 2).unwrap();
        assert_eq!(s.shards(&b).unwrap(), vec![newer.clone()]);
        // Purging: only finished jobs, with their shards.
        assert!(!s.delete_job(&b).unwrap());
        s.finish(&b, JobState::Done, None).unwrap();
        assert!(s.delete_job(&b).unwrap());
        assert!(s.job(&b).unwrap().is_none() && s.shards(&b).unwrap().is_empty());
    }

    #[test]
    fn a_database_from_a_newer_binary_is_refused() {
        let dir = tempfile::tempdir().unwrap();
        let db = dir.path().join("vapo.sqlite");
        {
            let c = Connection::open(&db).unwrap();
            c.pragma_update(None, "user_version", 99).unwrap();
        }
        let err = Store::open(&db).err().unwrap().to_string();
        assert!(err.contains("schema version 99 is newer"), "{err}");
    }
}
