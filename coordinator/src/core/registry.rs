//! The worker registry: registration under its rate bucket, who was heard from when, the
//! leases each holds, and forgetting the silent ones.

use super::*;

impl Coordinator {
    /// Registers a worker, checking its protocol version.
    pub fn register(&mut self, version: u32, name: &str, threads: u32) -> Result<WorkerId> {
        if version != PROTOCOL_VERSION {
            self.metrics.refuse("register", "protocol_version");
            return Err(CoordError::request(
                "protocol_version",
                format!(
                    "worker speaks protocol {version}, this coordinator speaks {PROTOCOL_VERSION}: run the same farm version on both"
                ),
            ));
        }
        if name.len() > 256 || threads > 4096 {
            self.metrics.refuse("register", "bad_request");
            return Err(CoordError::request(
                "name",
                "expected a name of at most 256 bytes and at most 4096 threads",
            ));
        }
        let now = self.now();
        let (tokens, at) = self.register_bucket;
        let tokens =
            (tokens + now.saturating_sub(at) as f64 / 1000.0 * REGISTER_PER_S).min(REGISTER_BURST);
        if tokens < 1.0 {
            self.register_bucket = (tokens, now);
            self.metrics.refuse("register", "rate");
            return Err(CoordError::Busy(format!(
                "registrations arrive faster than {REGISTER_PER_S} per second; retry in a moment"
            )));
        }
        self.register_bucket = (tokens - 1.0, now);
        if self.workers.len() >= self.limits.max_workers {
            self.forget_idle_workers(now);
        }
        if self.workers.len() >= self.limits.max_workers {
            self.metrics.refuse("register", "too_many_workers");
            return Err(CoordError::Busy(format!(
                "{} workers registered, the limit is {}",
                self.workers.len(),
                self.limits.max_workers
            )));
        }
        let id = loop {
            let id = WorkerId(random_u64()?);
            if !self.workers.contains_key(&id) {
                break id;
            }
        };
        self.workers.insert(
            id,
            WorkerInfo {
                name: name.into(),
                threads,
                last_seen_ms: now,
                registered_ms: now,
                completed: 0,
                last_lease: None,
            },
        );
        self.metrics.registered.inc();
        info!(
            worker = format!("{:016x}", id.0),
            name, threads, "worker registered"
        );
        Ok(id)
    }

    pub(super) fn credit(&mut self, worker: WorkerId) {
        if let Some(w) = self.workers.get_mut(&worker) {
            w.completed += 1;
        }
    }

    pub(super) fn seen(&mut self, worker: WorkerId, rpc: &str) -> Result<()> {
        let now = self.now();
        match self.workers.get_mut(&worker) {
            Some(w) => {
                w.last_seen_ms = now;
                Ok(())
            }
            None => {
                self.metrics.refuse(rpc, "unknown_worker");
                Err(CoordError::request(
                    "worker_id",
                    format!(
                        "unknown worker {:016x} (register first; the coordinator may have restarted)",
                        worker.0
                    ),
                ))
            }
        }
    }

    /// Leases `worker` holds across the running jobs.
    pub(super) fn held_by(&self, worker: WorkerId) -> u32 {
        self.jobs
            .values()
            .filter(|j| !j.state.is_terminal())
            .map(|j| j.table.held_by(worker))
            .sum()
    }

    /// Forgets workers silent for [`WORKER_FORGET_MS`] that hold no lease.
    pub(super) fn forget_idle_workers(&mut self, now: u64) {
        let silent: Vec<WorkerId> = self
            .workers
            .iter()
            .filter(|(_, w)| now.saturating_sub(w.last_seen_ms) >= WORKER_FORGET_MS)
            .map(|(id, _)| *id)
            .collect();
        for id in silent {
            if self.held_by(id) == 0 {
                self.workers.remove(&id);
            }
        }
    }

    pub(super) fn fresh_workers(&self, now: u64) -> u32 {
        let fresh = 3 * self.heartbeat_ms.max(1000);
        self.workers
            .values()
            .filter(|w| now.saturating_sub(w.last_seen_ms) <= fresh)
            .count() as u32
    }

    /// Workers registered.
    pub fn worker_count(&self) -> usize {
        self.workers.len()
    }
}
