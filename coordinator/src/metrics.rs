//! Prometheus metrics (the `prometheus-client` crate): counters and per-job gauges kept up to
//! date as the state changes, so a scrape encodes atomics and never takes the state lock or
//! scans tasks.

use prometheus_client::encoding::EncodeLabelSet;
use prometheus_client::metrics::counter::Counter;
use prometheus_client::metrics::family::Family;
use prometheus_client::metrics::gauge::Gauge;
use prometheus_client::metrics::histogram::Histogram;
use prometheus_client::registry::Registry;

use crate::ids::JobId;
use crate::tasks::Counts;

/// Labels of a refused request.
#[derive(Debug, Clone, Hash, PartialEq, Eq, EncodeLabelSet)]
pub struct RefusalLabels {
    /// The RPC (`heartbeat`, `complete`, `fail`, `submit`, ...).
    pub rpc: String,
    /// Why (`stale`, `not_holder`, `unknown_job`, `wrong_role`, `bad_result`, ...).
    pub reason: String,
}

/// Labels of a per-job task gauge.
#[derive(Debug, Clone, Hash, PartialEq, Eq, EncodeLabelSet)]
pub struct TaskLabels {
    /// The job.
    pub job: u64,
    /// `pending`, `running`, `done` or `quarantined`.
    pub state: String,
}

/// Labels of an RPC timing.
#[derive(Debug, Clone, Hash, PartialEq, Eq, EncodeLabelSet)]
pub struct RpcLabels {
    /// The RPC.
    pub rpc: String,
}

/// A histogram constructor.
pub type HistogramFn = fn() -> Histogram;

/// 1 ms to 30 s, with the bounds alerts are written against (0.05, 0.1, 2.5 s).
fn rpc_histogram() -> Histogram {
    Histogram::new([
        0.001, 0.0025, 0.005, 0.01, 0.025, 0.05, 0.1, 0.25, 0.5, 1.0, 2.5, 5.0, 10.0, 30.0,
    ])
}

/// Every metric the coordinator exports.
#[derive(Debug)]
pub struct Metrics {
    registry: Registry,
    /// Leases granted.
    pub leases: Counter,
    /// Completions committed.
    pub completed: Counter,
    /// Task failures reported by workers (counted toward quarantine).
    pub failures: Counter,
    /// Leases handed back by stopping workers.
    pub handed_back: Counter,
    /// Failures of a worker's machine or of the store (retried, not counted).
    pub environment_failures: Counter,
    /// Leases that expired.
    pub expired: Counter,
    /// Tasks quarantined.
    pub quarantined: Counter,
    /// Worker registrations.
    pub registered: Counter,
    /// Requests refused, by RPC and reason.
    pub refused: Family<RefusalLabels, Counter>,
    /// Tasks by job and state.
    pub tasks: Family<TaskLabels, Gauge>,
    /// Jobs not yet over.
    pub running_jobs: Gauge,
    /// Time a handler spent on its call, waiting for the state lock included (a lease's
    /// long-poll wait excluded), by RPC.
    pub rpc_seconds: Family<RpcLabels, Histogram, HistogramFn>,
    /// Restarts on this state.
    pub generation: Gauge,
    /// Handles of the hot RPCs' histograms, looked up once (a family lookup allocates).
    hot: Vec<(&'static str, Histogram)>,
    /// The refusal counts again, listable (a metric family cannot be iterated): what the
    /// console shows. Keys are the code's own RPC and reason names, so it stays small.
    refusal_totals: std::sync::Mutex<std::collections::BTreeMap<(String, String), u64>>,
}

/// The RPCs timed on every call.
const HOT_RPCS: [&str; 5] = ["lease", "heartbeat", "complete", "fail", "status"];

/// A job's task gauges, looked up once.
#[derive(Debug, Clone)]
pub struct JobGauges([Gauge; 4]);

impl JobGauges {
    /// Sets them from a job's counts (four atomic stores).
    pub fn set(&self, c: Counts) {
        for (g, v) in self
            .0
            .iter()
            .zip([c.pending, c.running, c.done, c.quarantined])
        {
            g.set(v as i64);
        }
    }
}

impl Metrics {
    /// A registry with every metric under the `farm_` prefix.
    pub fn new() -> Self {
        let mut registry = Registry::with_prefix("farm");
        let m = Metrics {
            leases: Counter::default(),
            completed: Counter::default(),
            failures: Counter::default(),
            handed_back: Counter::default(),
            environment_failures: Counter::default(),
            expired: Counter::default(),
            quarantined: Counter::default(),
            registered: Counter::default(),
            refused: Family::default(),
            tasks: Family::default(),
            running_jobs: Gauge::default(),
            rpc_seconds: Family::new_with_constructor(rpc_histogram as HistogramFn),
            generation: Gauge::default(),
            registry: Registry::default(),
            hot: Vec::new(),
            refusal_totals: Default::default(),
        };
        registry.register("leases", "Leases granted", m.leases.clone());
        registry.register(
            "completions",
            "Task completions committed",
            m.completed.clone(),
        );
        registry.register(
            "task_failures",
            "Task failures reported by workers (counted toward quarantine)",
            m.failures.clone(),
        );
        registry.register(
            "leases_handed_back",
            "Leases handed back by stopping workers",
            m.handed_back.clone(),
        );
        registry.register(
            "environment_failures",
            "Failures of a worker's machine or of the output store; retried, not counted toward quarantine",
            m.environment_failures.clone(),
        );
        registry.register("leases_expired", "Leases that expired", m.expired.clone());
        registry.register(
            "tasks_quarantined",
            "Tasks quarantined after repeated failures",
            m.quarantined.clone(),
        );
        registry.register(
            "workers_registered",
            "Worker registrations",
            m.registered.clone(),
        );
        registry.register(
            "requests_refused",
            "Requests refused, by RPC and reason (stale or foreign lease, wrong role, bad input)",
            m.refused.clone(),
        );
        registry.register("tasks", "Tasks by job and state", m.tasks.clone());
        registry.register("running_jobs", "Jobs not yet over", m.running_jobs.clone());
        registry.register(
            "rpc_seconds",
            "Time a handler spent on its call, state lock wait included (a lease's long-poll excluded)",
            m.rpc_seconds.clone(),
        );
        registry.register(
            "generation",
            "Coordinator restarts on this state",
            m.generation.clone(),
        );
        let hot = HOT_RPCS
            .iter()
            .map(|r| {
                let h = m
                    .rpc_seconds
                    .get_or_create(&RpcLabels { rpc: (*r).into() })
                    .clone();
                (*r, h)
            })
            .collect();
        Metrics { registry, hot, ..m }
    }

    /// Removes a job's task gauges (a job that is over): a coordinator that runs for months
    /// exports its running jobs' series only, and a scrape stays the same size.
    pub fn forget_job(&self, job: JobId) {
        for state in ["pending", "running", "done", "quarantined"] {
            self.tasks.remove(&TaskLabels {
                job: job.0,
                state: state.into(),
            });
        }
    }

    /// The gauges of a job's tasks by state.
    pub fn job_gauges(&self, job: JobId) -> JobGauges {
        let g = |state: &str| {
            self.tasks
                .get_or_create(&TaskLabels {
                    job: job.0,
                    state: state.into(),
                })
                .clone()
        };
        JobGauges([g("pending"), g("running"), g("done"), g("quarantined")])
    }

    /// Counts a refusal.
    pub fn refuse(&self, rpc: &str, reason: &str) {
        self.refused
            .get_or_create(&RefusalLabels {
                rpc: rpc.into(),
                reason: reason.into(),
            })
            .inc();
        if let Ok(mut t) = self.refusal_totals.lock() {
            *t.entry((rpc.to_string(), reason.to_string())).or_default() += 1;
        }
    }

    /// Every (RPC, reason, count) refused so far, by RPC and reason.
    pub fn refusal_totals(&self) -> Vec<(String, String, u64)> {
        self.refusal_totals
            .lock()
            .map(|t| {
                t.iter()
                    .map(|((r, w), n)| (r.clone(), w.clone(), *n))
                    .collect()
            })
            .unwrap_or_default()
    }

    /// How often `rpc` was refused for `reason` so far.
    pub fn refusals(&self, rpc: &str, reason: &str) -> u64 {
        self.refused
            .get_or_create(&RefusalLabels {
                rpc: rpc.into(),
                reason: reason.into(),
            })
            .get()
    }

    /// Records how long one call of `rpc` took.
    pub fn time(&self, rpc: &str, since: std::time::Instant) {
        let secs = since.elapsed().as_secs_f64();
        match self.hot.iter().find(|(r, _)| *r == rpc) {
            Some((_, h)) => h.observe(secs),
            None => self
                .rpc_seconds
                .get_or_create(&RpcLabels { rpc: rpc.into() })
                .observe(secs),
        }
    }

    /// OpenMetrics text. Fails only when a metric cannot be written; the endpoint answers 500
    /// then, never an empty or truncated page a scraper would take for zeros.
    pub fn encode(&self) -> Result<String, std::fmt::Error> {
        let mut s = String::new();
        prometheus_client::encoding::text::encode(&mut s, &self.registry)?;
        Ok(s)
    }
}

impl Default for Metrics {
    fn default() -> Self {
        Self::new()
    }
}
