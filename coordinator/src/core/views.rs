//! What the console reads from the state, as plain data: workers with their leases and
//! throughput, and a job's detail (quarantined tasks with their reasons, label statistics
//! while it runs). Every list is bounded, whatever the fleet's or the job's size.

use farm_report::LabelStats;
use farm_rpc::view::StatusView;

use super::Coordinator;
use crate::error::Result;
use crate::ids::JobId;

/// Most workers a console page lists (the most recently heard from).
pub const MAX_WORKERS_SHOWN: usize = 500;
/// Most quarantined tasks a job page lists (the lowest ids); the total is shown beside.
pub const MAX_QUARANTINE_SHOWN: usize = 100;

/// One registered worker, as the console shows it.
#[derive(Debug, Clone, PartialEq)]
pub struct WorkerRow {
    /// Its id (hex, as logs spell it).
    pub id: String,
    /// The name it registered with (the worker's own words: escape before showing).
    pub name: String,
    /// Threads it runs tasks on.
    pub threads: u32,
    /// Leases it holds now, over every job.
    pub leases: u32,
    /// Seconds since its last request (a heartbeat, lease or completion).
    pub last_seen_s: f64,
    /// Tasks it completed.
    pub completed: u64,
    /// Completions per minute since it registered.
    pub per_minute: f64,
    /// Its last lease: job, task, seconds ago.
    pub last_lease: Option<(u64, u64, f64)>,
}

/// A job as its console page shows it.
#[derive(Debug, Clone)]
pub struct JobDetail {
    /// Its status (what `farm status` shows).
    pub status: StatusView,
    /// Quarantined tasks and why, at most [`MAX_QUARANTINE_SHOWN`].
    pub quarantined: Vec<(u64, String)>,
    /// Job seed.
    pub seed: u64,
    /// Scenes asked for.
    pub scenes: u64,
    /// A physics-only job (labels, no shards).
    pub labels_only: bool,
    /// Label tasks committed (the key under which [`JobDetail::labels`] may be cached).
    pub labels_committed: usize,
    /// The labels so far, while the job runs and `with_labels` was asked; `None` once over
    /// (its label records are dropped then: the published shards hold them).
    pub labels: Option<LabelStats>,
}

impl Coordinator {
    /// The registered workers, most recently heard from first.
    pub fn workers_view(&self) -> Vec<WorkerRow> {
        let now = self.now();
        let secs = |ms: u64| now.saturating_sub(ms) as f64 / 1000.0;
        let mut rows: Vec<(u64, WorkerRow)> = self
            .workers
            .iter()
            .map(|(id, w)| {
                let up_min = (secs(w.registered_ms) / 60.0).max(1.0 / 60.0);
                let row = WorkerRow {
                    id: format!("{:016x}", id.0),
                    name: w.name.clone(),
                    threads: w.threads,
                    leases: self.held_by(*id),
                    last_seen_s: secs(w.last_seen_ms),
                    completed: w.completed,
                    per_minute: w.completed as f64 / up_min,
                    last_lease: w.last_lease.map(|(j, t, at)| (j.0, t.0, secs(at))),
                };
                (w.last_seen_ms, row)
            })
            .collect();
        rows.sort_by(|a, b| b.0.cmp(&a.0).then_with(|| a.1.id.cmp(&b.1.id)));
        rows.into_iter()
            .take(MAX_WORKERS_SHOWN)
            .map(|(_, r)| r)
            .collect()
    }

    /// A job's detail; `with_labels` counts its committed labels (O(scenarios)) and is
    /// skipped by a caller whose cache is current for [`JobDetail::labels_committed`].
    pub fn job_detail(&self, id: JobId, with_labels: bool) -> Result<JobDetail> {
        let status = self.status(id)?;
        let Some(job) = self.jobs.get(&id) else {
            // Over: only the last status is kept.
            return Ok(JobDetail {
                status,
                quarantined: Vec::new(),
                seed: 0,
                scenes: 0,
                labels_only: false,
                labels_committed: 0,
                labels: None,
            });
        };
        let mut quarantined: Vec<(u64, String)> = job
            .table
            .quarantined()
            .into_iter()
            .map(|(t, e)| (t.0, e))
            .collect();
        quarantined.truncate(MAX_QUARANTINE_SHOWN);
        let spec = job.spec();
        Ok(JobDetail {
            status,
            quarantined,
            seed: spec.generation.seed,
            scenes: spec.generation.scene_count(),
            labels_only: spec.labels_only,
            labels_committed: job.labels_committed(),
            labels: with_labels.then(|| job.label_stats()),
        })
    }

    /// Quarantined tasks of the running jobs with their reasons, (job, task, reason), at most
    /// `max`, oldest job first: what the jobs page lists (a job that is over lists its
    /// manifest's on its own page).
    pub fn quarantined_running(&self, max: usize) -> Vec<(u64, u64, String)> {
        let mut out = Vec::new();
        for (id, job) in &self.jobs {
            if out.len() >= max {
                break;
            }
            for (t, e) in job.table.quarantined() {
                if out.len() >= max {
                    break;
                }
                out.push((id.0, t.0, e));
            }
        }
        out
    }

    /// Whether `id` names a job this coordinator knows.
    pub fn knows_job(&self, id: JobId) -> bool {
        self.jobs.contains_key(&id) || self.finished.contains_key(&id)
    }
}
