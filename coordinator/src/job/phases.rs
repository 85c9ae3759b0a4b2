//! A job's phase transitions: the split plan and shard tasks once every scene is labelled, and
//! the final files once every shard is published or quarantined.

use super::*;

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
    /// final files to write (again after a back-off when the last try failed).
    pub fn advance(&mut self, now_ms: u64) -> Result<Option<Effect>> {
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
        let Some(f) = self.finalize_effect()? else {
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

    pub(super) fn labelled(&self) -> (LabelledScenes, Summary) {
        let mut scenes = LabelledScenes::new();
        let mut summary = Summary::default();
        for outcomes in self.outcomes.values() {
            for o in outcomes {
                summary.add_with(o, &self.spec.generation.label);
                if let SceneOutcome::Labelled {
                    scene, scenarios, ..
                } = o
                {
                    scenes.insert(scene.id, (scene.clone(), scenarios.clone()));
                }
            }
        }
        (scenes, summary)
    }

    pub(super) fn plan_shards(&mut self) -> Result<()> {
        let (scenes, _) = self.labelled();
        let seed = self.spec.generation.seed;
        let split_plan = plan(seed, &ds::classes(&scenes), &self.spec.split)?;
        if self.spec.labels_only {
            self.split_plan = Some(split_plan);
            return Ok(());
        }
        let tasks = ds::plan_shards(seed, &scenes, &split_plan, &self.spec.dataset_config(1));
        for (i, t) in tasks.into_iter().enumerate() {
            let id = TaskId(self.first_shard_task + i as u64);
            self.shards.insert(id, t);
            if self.table.get(id).is_none() {
                self.table.insert(id, TaskState::Pending, 0);
            }
        }
        self.split_plan = Some(split_plan);
        Ok(())
    }

    /// A physics-only job's output: one label record per line, in scene order.
    pub(super) fn labels_jsonl(scenes: &LabelledScenes) -> Result<Vec<u8>> {
        let mut out = Vec::new();
        for (_, labels) in scenes.values() {
            for l in labels {
                serde_json::to_writer(&mut out, l)
                    .map_err(|e| CoordError::request("labels", e.to_string()))?;
                out.push(b'\n');
            }
        }
        Ok(out)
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
                Some(Work::Shard(s)) => format!("shard task {} ({}): {error}", id.0, s.path),
                None => format!("task {}: {error}", id.0),
            })
            .collect()
    }

    pub(super) fn finalize_effect(&self) -> Result<Option<Finalize>> {
        let Some(split_plan) = &self.split_plan else {
            return Ok(None);
        };
        let (scenes, summary) = self.labelled();
        let mut shards: Vec<(Split, ShardEntry)> = Vec::new();
        for (id, e) in &self.published {
            if let Some(t) = self.shards.get(id) {
                shards.push((t.split, e.clone()));
            }
        }
        let splits = ds::split_entries(split_plan, &shards);
        let manifest = farm_plan::metadata::manifest(
            &self.spec.generation,
            splits,
            &summary,
            split_plan.max_gap_pp,
            self.quarantined(),
        )?;
        let labels = if self.spec.labels_only {
            Some(Self::labels_jsonl(&scenes)?)
        } else {
            None
        };
        Ok(Some(Finalize {
            job: self.id,
            store: self.store.clone(),
            confined: self.confined.clone(),
            labels,
            temp_dirs: Split::ALL.iter().map(|s| s.as_str().to_string()).collect(),
            manifest: Box::new(manifest),
        }))
    }
}
