//! A job's shard tasks as workers meet them: the document of a leased task (a shard's scenes
//! and labels read back from the committed label rows), its result checked into a
//! publication, and the publication's row.

use super::*;

/// A label task's committed result with its scenes' records left undecoded.
#[derive(serde::Deserialize)]
struct RawOutcomes<'a> {
    #[serde(borrow)]
    outcomes: Vec<&'a serde_json::value::RawValue>,
}

impl Job {
    /// The document of a task; a shard task's scenes and labels are read from `rows`.
    pub fn document(
        &self,
        id: TaskId,
        attempt: LeaseId,
        rows: &dyn JobRows,
    ) -> Result<(bool, TaskDoc)> {
        let work = self
            .work(id)
            .ok_or_else(|| CoordError::request("task_id", format!("unknown task {}", id.0)))?;
        let doc = match work {
            Work::Label { first, count } => TaskDoc::Label {
                generation: self.spec.generation.clone(),
                first,
                count,
            },
            Work::Shard(i, sh) => TaskDoc::Shard {
                generation: self.spec.generation.clone(),
                render: self.spec.render.clone(),
                tmp: self.spec.out.join(&self.temp_rel(&sh, attempt)),
                task: self.shard_task(i, rows)?,
            },
        };
        Ok((matches!(work, Work::Label { .. }), doc))
    }

    /// Shard `i` with its scenes and labels, read from the label tasks' committed results.
    fn shard_task(&self, i: usize, rows: &dyn JobRows) -> Result<ds::ShardTask> {
        let (Some(split), Some(shards)) = (&self.split, &self.shards) else {
            return Err(CoordError::request("task_id", "phase 2 is not planned"));
        };
        let per = u64::from(self.spec.tasks.scenes_per_task).max(1);
        let mut fetch = |slot: usize| -> farm_plan::Result<_> {
            let scene = slot as u64;
            let task = scene / per + 1;
            let missing = |m: String| farm_plan::PlanError::config("state", m);
            let bytes = rows
                .result(task)
                .map_err(|e| missing(e.to_string()))?
                .ok_or_else(|| missing(format!("label task {task} has no committed result")))?;
            // Only this scene's record is decoded: the rest of its task's result is scanned,
            // not built (a row holds `scenes_per_task` scenes; docs/benchmarks.md,
            // "Coordinator memory").
            let r: RawOutcomes<'_> = serde_json::from_slice(&bytes)
                .map_err(|e| missing(format!("label task {task}: {e}")))?;
            let at = (scene - (task - 1) * per) as usize;
            let raw = r
                .outcomes
                .get(at)
                .ok_or_else(|| missing(format!("label task {task} does not hold scene {scene}")))?;
            match serde_json::from_str::<SceneOutcome>(raw.get()) {
                Ok(SceneOutcome::Labelled {
                    scene: s,
                    scenarios,
                    ..
                }) if s.id.0 == scene => Ok((s, scenarios)),
                Ok(_) => Err(missing(format!(
                    "label task {task} does not hold scene {scene} labelled"
                ))),
                Err(e) => Err(missing(format!("label task {task}, scene {scene}: {e}"))),
            }
        };
        Ok(shards.task(&self.tally, split, i, &mut fetch)?)
    }

    /// Unique to (task, attempt): a retried or duplicated task never writes over another's file.
    fn temp_rel(&self, task: &ShardOutline, attempt: LeaseId) -> String {
        ds::temp_rel(&task.path(), &format!("a{:x}", attempt.0))
    }

    /// A shard task's result document: checked against the task, and the publication to
    /// carry out (the file itself is checked there, outside the lock).
    pub fn publish_effect(
        &self,
        id: TaskId,
        lease: LeaseId,
        worker: WorkerId,
        r: &ShardResult,
    ) -> Result<PublishShard> {
        let bad = |m: String| CoordError::request("result", m);
        let Some(Work::Shard(_, task)) = self.work(id) else {
            return Err(bad(format!("task {} is not a shard task", id.0)));
        };
        if r.scenarios != u64::from(task.scenarios) || r.positives > r.scenarios {
            return Err(bad(format!(
                "{} scenarios ({} stable), the task lists {}",
                r.scenarios, r.positives, task.scenarios
            )));
        }
        let sha_ok = r.sha256.len() == 64 && r.sha256.bytes().all(|b| b.is_ascii_hexdigit());
        if !sha_ok {
            return Err(bad("sha256: expected 64 hex digits".into()));
        }
        Ok(PublishShard {
            job: self.id,
            task: id,
            lease,
            worker,
            store: self.store.clone(),
            confined: self.confined.clone(),
            tmp: self.temp_rel(&task, lease),
            expect: ShardEntry {
                path: task.path(),
                bytes: r.bytes,
                sha256: r.sha256.to_ascii_lowercase(),
                scenarios: r.scenarios,
                positives: r.positives,
            },
        })
    }

    /// A shard was published: the row to commit.
    pub fn shard_published(&mut self, id: TaskId, entry: ShardEntry) -> Result<TaskRow> {
        let bytes =
            serde_json::to_vec(&entry).map_err(|e| CoordError::request("result", e.to_string()))?;
        self.published.insert(id, entry);
        Ok(self.done_row(id, bytes))
    }
}
