//! Durable job state in SQLite (WAL): jobs, the outcome of every settled task (done with its
//! result, or quarantined with its error), failure counts, and the coordinator's generation.
//! Leases are not stored: a restarted coordinator bumps its generation, which makes every lease
//! issued before the crash stale, and re-leases whatever was not committed. Committed tasks are
//! never redone. A job reads its rows back through [`JobRows`], one at a time.

use crate::states::{StoredJobState, StoredTaskState};
use farm_rpc::view::JobStateName;
use std::path::{Path, PathBuf};

use rusqlite::{params, Connection, OptionalExtension};

use crate::error::{CoordError, Result};

/// A recorded job.
#[derive(Debug, Clone, PartialEq)]
pub struct JobRow {
    /// Its id.
    pub id: u64,
    /// The spec, as TOML.
    pub spec_toml: String,
    /// Its output root.
    pub out: String,
    /// Running, or how it ended.
    pub state: StoredJobState,
    /// Why it failed.
    pub error: String,
    /// Share of leases.
    pub priority: u32,
}

/// A job row. One this build cannot read (an unknown state, a damaged column) fails that job
/// alone, with the reason, so the coordinator starts and serves the rest.
fn job_row(r: &rusqlite::Row<'_>) -> rusqlite::Result<JobRow> {
    let id = r.get::<_, i64>(0)? as u64;
    let read = || -> rusqlite::Result<JobRow> {
        Ok(JobRow {
            id,
            spec_toml: r.get(1)?,
            out: r.get(2)?,
            state: r.get(3)?,
            error: r.get(4)?,
            priority: r.get(5)?,
        })
    };
    Ok(read().unwrap_or_else(|e| JobRow {
        id,
        spec_toml: r.get(1).unwrap_or_default(),
        out: r.get(2).unwrap_or_default(),
        state: StoredJobState::Over(JobStateName::Failed),
        error: format!("damaged row in the state database: {e}"),
        priority: r.get(5).unwrap_or(1),
    }))
}

/// A recorded task outcome.
#[derive(Debug, Clone, PartialEq)]
pub struct TaskRow {
    /// The task.
    pub task: u64,
    /// Done, quarantined or pending (failures counted, not settled).
    pub state: StoredTaskState,
    /// Failures so far.
    pub failures: u32,
    /// The result document (done).
    pub result: Vec<u8>,
    /// The last error.
    pub error: String,
}

/// The state database.
#[derive(Debug)]
pub struct Store {
    conn: Connection,
    path: PathBuf,
}

impl Store {
    /// Opens (creating) `dir/coordinator.sqlite`.
    pub fn open(dir: &Path) -> Result<Self> {
        std::fs::create_dir_all(dir).map_err(CoordError::io(dir))?;
        let path = dir.join("coordinator.sqlite");
        let conn = Connection::open(&path).map_err(|e| store_err(&path, e))?;
        let s = Store { conn, path };
        // WAL + NORMAL: a commit is durable against a process crash (the case that matters
        // for a killed coordinator); an OS crash may lose the last commits, which are redone.
        s.conn
            .execute_batch(
                "PRAGMA journal_mode = WAL;
                 PRAGMA synchronous = NORMAL;
                 CREATE TABLE IF NOT EXISTS meta (key TEXT PRIMARY KEY, value TEXT NOT NULL);
                 CREATE TABLE IF NOT EXISTS jobs (
                    id INTEGER PRIMARY KEY, spec_toml TEXT NOT NULL, out TEXT NOT NULL,
                    state TEXT NOT NULL, error TEXT NOT NULL DEFAULT '');
                 CREATE TABLE IF NOT EXISTS tasks (
                    job INTEGER NOT NULL, task INTEGER NOT NULL, state TEXT NOT NULL,
                    failures INTEGER NOT NULL, result BLOB NOT NULL, error TEXT NOT NULL,
                    PRIMARY KEY (job, task));",
            )
            .map_err(|e| s.err(e))?;
        // State written by protocol-1 coordinators has no priority column.
        let has_priority = s.conn.prepare("SELECT priority FROM jobs LIMIT 0").is_ok();
        if !has_priority {
            s.conn
                .execute_batch("ALTER TABLE jobs ADD COLUMN priority INTEGER NOT NULL DEFAULT 1")
                .map_err(|e| s.err(e))?;
        }
        Ok(s)
    }

    /// Opens an existing state database to read from it beside the coordinator's own
    /// connection (WAL lets readers run while it commits).
    pub fn open_reader(path: &Path) -> Result<Self> {
        let conn = Connection::open_with_flags(path, rusqlite::OpenFlags::SQLITE_OPEN_READ_ONLY)
            .map_err(|e| store_err(path, e))?;
        Ok(Store {
            conn,
            path: path.to_path_buf(),
        })
    }

    /// The database file.
    pub fn path(&self) -> &Path {
        &self.path
    }

    fn err(&self, e: rusqlite::Error) -> CoordError {
        store_err(&self.path, e)
    }

    /// Increments and returns the generation (once per coordinator start), with a full sync:
    /// worker ids of a generation must never be handed out again after a power cut.
    pub fn bump_generation(&self) -> Result<u64> {
        self.conn
            .execute_batch("PRAGMA synchronous = FULL")
            .map_err(|e| self.err(e))?;
        let next = self.bump_generation_inner();
        self.conn
            .execute_batch("PRAGMA synchronous = NORMAL")
            .map_err(|e| self.err(e))?;
        next
    }

    fn bump_generation_inner(&self) -> Result<u64> {
        let cur: Option<String> = self
            .conn
            .query_row("SELECT value FROM meta WHERE key = 'generation'", [], |r| {
                r.get(0)
            })
            .optional()
            .map_err(|e| self.err(e))?;
        let next = cur.and_then(|v| v.parse::<u64>().ok()).unwrap_or(0) + 1;
        self.conn
            .execute(
                "INSERT INTO meta (key, value) VALUES ('generation', ?1)
                 ON CONFLICT(key) DO UPDATE SET value = excluded.value",
                params![next.to_string()],
            )
            .map_err(|e| self.err(e))?;
        Ok(next)
    }

    /// Records a new job; returns its id.
    pub fn insert_job(&self, spec_toml: &str, out: &str, priority: u32) -> Result<u64> {
        self.conn
            .execute(
                "INSERT INTO jobs (spec_toml, out, state, priority) VALUES (?1, ?2, ?3, ?4)",
                params![spec_toml, out, StoredJobState::Running, priority],
            )
            .map_err(|e| self.err(e))?;
        Ok(self.conn.last_insert_rowid() as u64)
    }

    /// Every job.
    pub fn jobs(&self) -> Result<Vec<JobRow>> {
        let mut st = self
            .conn
            .prepare("SELECT id, spec_toml, out, state, error, priority FROM jobs ORDER BY id")
            .map_err(|e| self.err(e))?;
        let rows = st.query_map([], job_row).map_err(|e| self.err(e))?;
        rows.collect::<rusqlite::Result<Vec<_>>>()
            .map_err(|e| self.err(e))
    }

    /// One job's row, read as [`Store::jobs`] reads each.
    pub fn job(&self, id: u64) -> Result<Option<JobRow>> {
        self.conn
            .query_row(
                "SELECT id, spec_toml, out, state, error, priority FROM jobs WHERE id = ?1",
                params![id as i64],
                job_row,
            )
            .optional()
            .map_err(|e| self.err(e))
    }

    /// Sets a job's state.
    pub fn set_job_state(&self, job: u64, state: StoredJobState, error: &str) -> Result<()> {
        self.conn
            .prepare_cached("UPDATE jobs SET state = ?2, error = ?3 WHERE id = ?1")
            .and_then(|mut st| st.execute(params![job as i64, state, error]))
            .map_err(|e| self.err(e))?;
        Ok(())
    }

    /// Records a task's state (upsert).
    pub fn put_task(&self, job: u64, row: &TaskRow) -> Result<()> {
        crate::failpoint::commit(false);
        // Cached: parsing the statement again for every completion was a large part of its
        // SQLite time (docs/benchmarks.md "The coordinator").
        self.conn
            .prepare_cached(
                "INSERT INTO tasks (job, task, state, failures, result, error)
                 VALUES (?1, ?2, ?3, ?4, ?5, ?6)
                 ON CONFLICT(job, task) DO UPDATE SET state = excluded.state,
                   failures = excluded.failures, result = excluded.result, error = excluded.error",
            )
            .and_then(|mut st| {
                st.execute(params![
                    job as i64,
                    row.task as i64,
                    row.state,
                    row.failures,
                    row.result,
                    row.error
                ])
            })
            .map_err(|e| self.err(e))?;
        crate::failpoint::commit(true);
        Ok(())
    }

    /// A job's recorded tasks (tests; a job reads them one at a time: [`JobRowsOf`]).
    pub fn tasks(&self, job: u64) -> Result<Vec<TaskRow>> {
        let mut out = Vec::new();
        self.each_task(job, &mut |r| {
            out.push(r);
            Ok(())
        })?;
        Ok(out)
    }

    /// A job's recorded tasks in task order, one at a time: a restart or a manifest of a job
    /// of 1e7 scenes never holds its results at once.
    pub fn each_task(&self, job: u64, f: &mut dyn FnMut(TaskRow) -> Result<()>) -> Result<()> {
        let mut st = self
            .conn
            .prepare_cached(
                "SELECT task, state, failures, result, error FROM tasks WHERE job = ?1 ORDER BY task",
            )
            .map_err(|e| self.err(e))?;
        let mut rows = st.query(params![job as i64]).map_err(|e| self.err(e))?;
        while let Some(r) = rows.next().map_err(|e| self.err(e))? {
            let row = (|| {
                Ok::<_, rusqlite::Error>(TaskRow {
                    task: r.get::<_, i64>(0)? as u64,
                    state: r.get(1)?,
                    failures: r.get(2)?,
                    result: r.get(3)?,
                    error: r.get(4)?,
                })
            })()
            .map_err(|e| self.err(e))?;
            f(row)?;
        }
        Ok(())
    }

    /// One task's committed result, when it is done.
    pub fn task_result(&self, job: u64, task: u64) -> Result<Option<Vec<u8>>> {
        self.conn
            .prepare_cached("SELECT state, result FROM tasks WHERE job = ?1 AND task = ?2")
            .and_then(|mut st| {
                st.query_row(params![job as i64, task as i64], |r| {
                    Ok((r.get::<_, StoredTaskState>(0)?, r.get::<_, Vec<u8>>(1)?))
                })
                .optional()
            })
            .map(|r| r.and_then(|(state, b)| (state == StoredTaskState::Done).then_some(b)))
            .map_err(|e| self.err(e))
    }
}

/// One job's rows in the state database, as the job reads them.
#[derive(Debug, Clone, Copy)]
pub struct JobRowsOf<'a> {
    /// The database.
    pub store: &'a Store,
    /// The job.
    pub job: u64,
}

impl JobRows for JobRowsOf<'_> {
    fn each(&self, f: &mut dyn FnMut(TaskRow) -> Result<()>) -> Result<()> {
        self.store.each_task(self.job, f)
    }

    fn result(&self, task: u64) -> Result<Option<Vec<u8>>> {
        self.store.task_result(self.job, task)
    }
}

/// A job's committed task rows.
pub trait JobRows {
    /// Every row, in task order, one at a time.
    fn each(&self, f: &mut dyn FnMut(TaskRow) -> Result<()>) -> Result<()>;
    /// One task's committed result (none when the task has no done row).
    fn result(&self, task: u64) -> Result<Option<Vec<u8>>>;
}

/// No rows: a job that has committed nothing.
#[derive(Debug, Clone, Copy, Default)]
pub struct NoRows;

impl JobRows for NoRows {
    fn each(&self, _: &mut dyn FnMut(TaskRow) -> Result<()>) -> Result<()> {
        Ok(())
    }

    fn result(&self, _: u64) -> Result<Option<Vec<u8>>> {
        Ok(None)
    }
}

/// Rows held in memory (tests).
impl JobRows for [TaskRow] {
    fn each(&self, f: &mut dyn FnMut(TaskRow) -> Result<()>) -> Result<()> {
        let mut sorted: Vec<&TaskRow> = self.iter().collect();
        sorted.sort_by_key(|r| r.task);
        for r in sorted {
            f(r.clone())?;
        }
        Ok(())
    }

    fn result(&self, task: u64) -> Result<Option<Vec<u8>>> {
        Ok(self
            .iter()
            .find(|r| r.task == task && r.state == StoredTaskState::Done)
            .map(|r| r.result.clone()))
    }
}

fn store_err(path: &Path, e: rusqlite::Error) -> CoordError {
    CoordError::Store {
        path: path.display().to_string(),
        message: e.to_string(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn state_survives_reopening() {
        let dir = tempfile::tempdir().unwrap();
        {
            let s = Store::open(dir.path()).unwrap();
            assert_eq!(s.bump_generation().unwrap(), 1);
            let j = s.insert_job("out = \"x\"", "x", 3).unwrap();
            s.put_task(
                j,
                &TaskRow {
                    task: 3,
                    state: StoredTaskState::Done,
                    failures: 1,
                    result: b"{}".to_vec(),
                    error: String::new(),
                },
            )
            .unwrap();
        }
        let s = Store::open(dir.path()).unwrap();
        assert_eq!(s.bump_generation().unwrap(), 2);
        let jobs = s.jobs().unwrap();
        assert_eq!(jobs.len(), 1);
        assert_eq!(jobs[0].priority, 3);
        let t = s.tasks(jobs[0].id).unwrap();
        assert_eq!(t.len(), 1);
        assert_eq!(
            (t[0].task, t[0].state, t[0].failures),
            (3, StoredTaskState::Done, 1)
        );
    }
}
