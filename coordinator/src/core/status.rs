//! What `farm status` reads: a job's progress, a finished job's row from the state, and the
//! bounded list of every job.

use super::*;

impl Coordinator {
    pub(super) fn view(&self, job: &Job, now: u64, workers: u32) -> StatusView {
        StatusView {
            job: job.id.0,
            state: job.state.kind(),
            error: match &job.state {
                JobState::Failed(e) => e.clone(),
                _ => String::new(),
            },
            phases: job.phases(now),
            workers,
            out: job.spec.out.to_string(),
            splits: job.splits().to_vec(),
            priority: job.priority,
            quarantined: job.table.counts().quarantined,
        }
    }

    pub(super) fn history_view(row: &JobRow, state: JobStateName) -> StatusView {
        StatusView {
            job: row.id,
            state,
            error: row.error.clone(),
            phases: Vec::new(),
            workers: 0,
            out: row.out.clone(),
            splits: Vec::new(),
            priority: row.priority,
            quarantined: 0,
        }
    }

    /// A job's status.
    pub fn status(&self, id: JobId) -> Result<StatusView> {
        let now = self.now();
        let workers = self.fresh_workers(now);
        if let Some(job) = self.jobs.get(&id) {
            return Ok(self.view(job, now, workers));
        }
        if let Some(v) = self.finished.get(&id) {
            return Ok(StatusView {
                workers,
                ..v.clone()
            });
        }
        Err(CoordError::request("job_id", format!("unknown job {id}")))
    }

    /// Every job, oldest first.
    pub fn list(&self) -> Vec<StatusView> {
        let now = self.now();
        let workers = self.fresh_workers(now);
        // The most recent jobs that are over, and every running one.
        let mut out: Vec<StatusView> = self
            .finished
            .values()
            .rev()
            .take(MAX_LISTED_OVER)
            .map(|v| StatusView {
                workers,
                ..v.clone()
            })
            .chain(self.jobs.values().map(|j| self.view(j, now, workers)))
            .collect();
        out.sort_by_key(|v| v.job);
        out
    }
}
