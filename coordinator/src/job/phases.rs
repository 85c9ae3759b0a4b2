//! A job's phase transitions: the split plan and shard tasks once every scene is labelled, and
//! the final files once every shard is published or quarantined.

use super::*;
use crate::effects::ManifestPlan;
use farm_plan::split::slots;
use std::path::Path;

impl Job {
    /// Plans phase 2 once phase 1 is settled (memory only: the split folders were made when
    /// the output was checked).
    pub(super) fn plan_if_labelled(&mut self, now_ms: u64) -> Result<()> {
        if self.state == JobState::Labelling && self.phase_settled(false) {
            self.phase_ms[0].1 = Some(now_ms);
            self.plan_shards()?;
            self.state = JobState::Rendering;
            self.phase_ms[1].0 = Some(now_ms);
        }
        Ok(())
    }

    /// Moves to the next phase when the current one is settled; once both are, returns the
    /// final files to write (again after a back-off when the last try failed), their summary
    /// to be read from the committed label results in the state database `state`.
    pub fn advance(&mut self, now_ms: u64, state: &Path) -> Result<Option<Effect>> {
        self.plan_if_labelled(now_ms)?;
        if self.state == JobState::Rendering && self.phase_settled(true) {
            self.phase_ms[1].1 = Some(now_ms);
            self.state = JobState::Publishing;
        }
        if self.state != JobState::Publishing
            || self.finalize_in_flight
            || now_ms < self.finalize_retry_at
        {
            return Ok(None);
        }
        let Some(f) = self.finalize_effect(state)? else {
            return Ok(None);
        };
        self.finalize_in_flight = true;
        Ok(Some(Effect::Finalize(f)))
    }

    /// The final files were written: the job is over.
    pub fn finalized(&mut self, manifest: &Manifest) {
        self.finalize_in_flight = false;
        self.summary = SplitSummary::of_manifest(manifest);
        self.state = if manifest.quarantined.is_empty() {
            JobState::Finished
        } else {
            JobState::Incomplete
        };
    }

    /// Writing the final files failed: tried again after a pause, a bounded number of times.
    pub fn finalize_failed(&mut self, error: &CoordError, now_ms: u64) {
        self.finalize_in_flight = false;
        self.finalize_attempts += 1;
        self.finalize_retry_at = now_ms.saturating_add(FINALIZE_BACKOFF_MS);
        if self.finalize_attempts >= MAX_FINALIZE_ATTEMPTS {
            self.state = JobState::Failed(format!(
                "writing the final files failed {} times: {error}",
                self.finalize_attempts
            ));
        }
    }

    pub(super) fn phase_settled(&self, shards: bool) -> bool {
        let range = if shards {
            SHARD_TASK_BASE..u64::MAX
        } else {
            0..SHARD_TASK_BASE
        };
        !self.table.any_open(range)
    }

    pub(super) fn plan_shards(&mut self) -> Result<()> {
        let seed = self.spec.generation.seed;
        let split = slots::plan_slots(seed, &self.tally, &self.spec.split)?;
        if !self.spec.labels_only {
            let cfg = self.spec.dataset_config(1);
            let views = |k| cfg.render.views_for(k);
            let tally = &self.tally;
            let plan = ds::outline(
                seed,
                tally,
                &split,
                &|slot| tally.key(slot).0,
                ds::Cut {
                    scenarios_per_shard: cfg.scenarios_per_shard,
                    shard_target_bytes: cfg.shard_target_bytes,
                    views: &views,
                },
            );
            for i in 0..plan.shards.len() as u64 {
                let id = TaskId(SHARD_TASK_BASE + i);
                if self.table.get(id).is_none() {
                    self.table.insert(id, TaskState::Pending, 0);
                }
            }
            self.shards = Some(plan);
        }
        self.split = Some(split);
        Ok(())
    }

    pub(super) fn quarantined(&self) -> Vec<String> {
        self.table
            .quarantined()
            .into_iter()
            .map(|(id, error)| match self.work(id) {
                Some(Work::Label { first, count }) => format!(
                    "label task {} (scenes {first}..{}): {error}",
                    id.0,
                    first + count
                ),
                Some(Work::Shard(_, s)) => format!("shard task {} ({}): {error}", id.0, s.path()),
                None => format!("task {}: {error}", id.0),
            })
            .collect()
    }

    pub(super) fn finalize_effect(&self, state: &Path) -> Result<Option<Finalize>> {
        let Some(split_plan) = &self.split else {
            return Ok(None);
        };
        let mut shards: Vec<(Split, ShardEntry)> = Vec::new();
        for (id, e) in &self.published {
            if let Some(Work::Shard(_, t)) = self.work(*id) {
                shards.push((t.split, e.clone()));
            }
        }
        Ok(Some(Finalize {
            job: self.id,
            store: self.store.clone(),
            confined: self.confined.clone(),
            temp_dirs: Split::ALL.iter().map(|s| s.as_str().to_string()).collect(),
            plan: Box::new(ManifestPlan {
                generation: self.spec.generation.clone(),
                splits: ds::split_entries(&split_plan.stats, &shards),
                max_gap_pp: split_plan.max_gap_pp,
                quarantined: self.quarantined(),
                state: state.to_path_buf(),
                job_row: self.id.0,
                label_tasks: self.label_tasks,
                labels_only: self.spec.labels_only,
            }),
        }))
    }
}
