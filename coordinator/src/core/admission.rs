//! Admission and restart: a job checked against the limits and the memory budget, submitted,
//! resumed, or re-admitted from the state at start-up, and installed in one place.

use super::*;

impl Coordinator {
    pub(super) fn unfinished_for(&self, out: &Location) -> Option<JobId> {
        self.jobs
            .values()
            .find(|j| &j.spec.out == out && !j.state.is_terminal())
            .map(|j| j.id)
    }

    /// The newest failed job for `out`, if any.
    pub(super) fn failed_for(&self, out: &Location) -> Option<JobId> {
        let out = out.to_string();
        self.finished
            .iter()
            .rev()
            .find(|(_, v)| v.state == JobStateName::Failed && v.out == out)
            .map(|(id, _)| *id)
    }

    /// Rebuilds a failed job from its stored spec and committed task rows and runs it again;
    /// refused (naming why) when the running-jobs limit is reached or the stored spec cannot
    /// be read.
    pub(super) fn reopen(&mut self, id: JobId) -> Result<()> {
        if self.running_jobs() >= self.limits.max_running_jobs {
            return Err(CoordError::Busy(format!(
                "{} jobs running, the limit is {}: wait for one to end or cancel one",
                self.running_jobs(),
                self.limits.max_running_jobs
            )));
        }
        let row = self
            .store
            .job(id.0)?
            .ok_or_else(|| CoordError::request("job_id", format!("unknown job {id}")))?;
        let refuse = |e: CoordError| CoordError::Spec {
            path: format!("job {id}"),
            field: "resume".into(),
            message: format!("the failed job cannot be resumed: {e}"),
        };
        let spec = ResolvedSpec::from_stored(&format!("job {id}"), &row.spec_toml)
            .map_err(|e| refuse(e.into()))?;
        readmit(&spec, &self.limits, &self.roots, self.committed_memory())?;
        let rows = JobRowsOf {
            store: &self.store,
            job: id.0,
        };
        let mut job = Job::build(spec, row.priority, &rows, self.now()).map_err(refuse)?;
        let committed = job.labels_committed();
        install(&mut job, id, &self.limits, &self.roots, self.vtime);
        self.store
            .set_job_state(id.0, StoredJobState::Running, "")?;
        self.finished.remove(&id);
        info!(job = id.0, committed, "failed job resumed");
        self.jobs.insert(id, job);
        self.metrics.running_jobs.set(self.running_jobs() as i64);
        self.advance(id)
    }

    /// Memory the running jobs may hold, by their admission estimates.
    pub fn committed_memory(&self) -> u64 {
        self.jobs
            .values()
            .filter(|j| !j.state.is_terminal())
            .map(|j| Job::memory_estimate(&j.spec))
            .sum()
    }

    /// The checks a submission passes before any work, once its output was admitted by
    /// [`AllowedRoots::admit`]: the coordinator's limits, no unfinished job for the same output
    /// unless resuming. Memory only.
    pub fn prepare_submit(&mut self, spec: ResolvedSpec, resume: bool) -> Result<Admission> {
        let refuse = |field: &str, message: String| CoordError::Spec {
            path: "<request>".into(),
            field: field.into(),
            message,
        };
        if let Some(id) = self.unfinished_for(&spec.out) {
            if resume {
                return Ok(Admission::Resume(id));
            }
            return Err(refuse(
                "out",
                format!(
                    "{} has an unfinished job (job {id}); resume it instead",
                    spec.out
                ),
            ));
        }
        if resume {
            if let Some(id) = self.failed_for(&spec.out) {
                // A failed job keeps its committed tasks: resuming rebuilds it from them and
                // retries the rest, instead of starting a second job over the same output.
                self.reopen(id)?;
                return Ok(Admission::Resume(id));
            }
        }
        admit_limits(&spec, &self.limits, self.committed_memory())?;
        if self.running_jobs() >= self.limits.max_running_jobs {
            return Err(CoordError::Busy(format!(
                "{} jobs running, the limit is {}: wait for one to end or cancel one",
                self.running_jobs(),
                self.limits.max_running_jobs
            )));
        }
        Ok(Admission::New(Box::new(spec)))
    }

    /// Commits a job built by [`Job::build`] from a spec [`Self::prepare_submit`] admitted (the
    /// checks are repeated: the lock was released in between). Returns (id, resumed).
    pub fn commit_submit(&mut self, mut job: Job, resume: bool) -> Result<(JobId, bool)> {
        match self.prepare_submit(job.spec.clone(), resume)? {
            Admission::Resume(id) => return Ok((id, true)),
            Admission::New(_) => {}
        }
        let toml = job.spec.to_stored()?;
        let id = JobId(
            self.store
                .insert_job(&toml, &job.spec.out.to_string(), job.priority)?,
        );
        install(&mut job, id, &self.limits, &self.roots, self.vtime);
        info!(job = id.0, out = %job.spec.out, tasks = job.table.counts().total, priority = job.priority, "job submitted");
        self.jobs.insert(id, job);
        self.advance(id)?;
        Ok((id, false))
    }

    /// Submits a job in one call, holding `self` throughout (for tests; the server and
    /// `farm local` admit, check the output and build the job outside the lock).
    pub fn submit(
        &mut self,
        mut spec: ResolvedSpec,
        resume: bool,
        priority: u32,
    ) -> Result<(JobId, bool)> {
        spec.out = self.roots.admit(&spec.out)?;
        match self.prepare_submit(spec, resume)? {
            Admission::Resume(id) => Ok((id, true)),
            Admission::New(spec) => {
                check_output(&spec)?;
                let job = Job::new(*spec, priority, self.now())?;
                self.commit_submit(job, resume)
            }
        }
    }
}

/// Makes a built job ready to run here: its id, its place in the fair share, the attempt cap
/// and the output's confinement. The one place a job is installed, at start-up, on resume and
/// on submit.
pub(super) fn install(job: &mut Job, id: JobId, limits: &Limits, roots: &AllowedRoots, pass: u64) {
    job.id = id;
    job.pass = pass;
    job.table.set_attempt_cap(limits.max_attempt_ms);
    if let Some(c) = roots.confine(&job.spec.out) {
        job.confine(c);
    }
}

pub(super) fn mib(bytes: u64) -> u64 {
    bytes.div_ceil(1 << 20)
}

/// The coordinator's own limits on one job: its scene count, and its memory estimate against
/// the budget — alone (a spec this coordinator can never run, refused as bad input) and beside
/// the running jobs' `committed` bytes (busy: it may fit once one ends).
pub(super) fn admit_limits(spec: &ResolvedSpec, limits: &Limits, committed: u64) -> Result<()> {
    let refuse = |field: &str, message: String| CoordError::Spec {
        path: "<request>".into(),
        field: field.into(),
        message,
    };
    let scenes = spec.generation.scene_count();
    if scenes > limits.max_scenes_per_job {
        return Err(refuse(
            "generation",
            format!(
                "{scenes} scenes asked for; this coordinator takes at most {} per job (params × scenes_per_param over tower, clutter and jenga)",
                limits.max_scenes_per_job
            ),
        ));
    }
    farm_plan::cost::check(spec, "<request>")?;
    let need = Job::memory_estimate(spec);
    if need > limits.memory_budget {
        return Err(refuse(
            "generation",
            format!(
                "{scenes} scenes need about {} MiB of coordinator memory, more than its whole budget of {} MiB (--memory-budget-mib); split the job or raise the budget",
                mib(need),
                mib(limits.memory_budget)
            ),
        ));
    }
    if committed.saturating_add(need) > limits.memory_budget {
        return Err(CoordError::Busy(format!(
            "this job needs about {} MiB of coordinator memory and the running jobs hold {} of the {} MiB budget (--memory-budget-mib): wait for one to end or cancel one",
            mib(need),
            mib(committed),
            mib(limits.memory_budget)
        )));
    }
    Ok(())
}

/// A stored job checked again at start-up (or on `--resume`) against today's roots and limits.
pub(super) fn readmit(
    spec: &ResolvedSpec,
    limits: &Limits,
    roots: &AllowedRoots,
    committed: u64,
) -> Result<()> {
    let admitted = roots.admit(&spec.out)?;
    if admitted != spec.out {
        return Err(CoordError::Spec {
            path: "<stored job>".into(),
            field: "out".into(),
            message: format!(
                "{} now resolves to {admitted} (a link changed since admission)",
                spec.out
            ),
        });
    }
    admit_limits(spec, limits, committed)
}
