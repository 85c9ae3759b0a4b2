//! `farm bench coordinator --job-scenes N`: one job of N scenes through the coordinator's own
//! state machine and SQLite state, in process — every label task leased and completed with a
//! synthetic result (one real smoke-tower label record, copied per scene with its stability
//! drawn afresh), phase 2 planned, the coordinator restarted on its state, every shard task
//! leased (its document read back from SQLite) and published as a small file, the manifest
//! written — reporting time per stage and the process's resident memory against the job's
//! admission estimate. 1e7 real scenes do not fit these cores; their records do fit its disk.

use std::path::Path;
use std::sync::Arc;
use std::time::Instant;

use serde::Serialize;

use farm_coordinator::clock::FakeClock;
use farm_coordinator::core::{Completion, Coordinator, Limits};
use farm_coordinator::effects::{self, Effect};
use farm_coordinator::ids::JobId;
use farm_coordinator::job::Job;
use farm_coordinator::roots::AllowedRoots;
use farm_dataset::Location;
use farm_plan::task_doc::{LabelResult, ShardResult, TaskDoc, TaskResult};
use farm_plan::{JobSpec, SceneOutcome};
use farm_schemas::pb::PROTOCOL_VERSION;
use farm_schemas::rng::Stream;
use farm_schemas::SceneId;

use crate::error::{LabError, Result};

/// What one run measured.
#[derive(Debug, Clone, Serialize)]
pub struct JobMemoryBench {
    /// Scenes in the job.
    pub scenes: u64,
    /// Scenes per label task.
    pub scenes_per_task: u32,
    /// Scenarios labelled (three per scene).
    pub scenarios: u64,
    /// Shard tasks planned.
    pub shards: u64,
    /// The job's admission estimate (MiB), `Job::memory_estimate`.
    pub estimate_mib: f64,
    /// Resident memory before the job was submitted (MiB).
    pub base_rss_mib: f64,
    /// Seconds to lease and commit every label result.
    pub label_s: f64,
    /// Seconds to plan the split and the shards (the completion that settled phase 1).
    pub plan_s: f64,
    /// Resident memory once planned (MiB).
    pub planned_rss_mib: f64,
    /// Seconds to reopen the coordinator on its state (the job rebuilt from SQLite).
    pub restart_s: f64,
    /// Resident memory after the restart, in a fresh coordinator (MiB; the process's peak
    /// still includes the first one's).
    pub restarted_rss_mib: f64,
    /// Seconds to lease, read back and publish every shard task.
    pub shard_s: f64,
    /// Mean time to build one shard task's document from SQLite (ms).
    pub doc_ms: f64,
    /// Seconds of the last shard's publication: the phase settles, and the manifest's summary
    /// is read from every committed label result.
    pub summary_s: f64,
    /// Seconds to write the final files.
    pub finalize_s: f64,
    /// Peak resident memory of the process (MiB).
    pub peak_rss_mib: f64,
    /// Peak above the base, per scene (bytes).
    pub peak_bytes_per_scene: f64,
    /// Whether the peak above the base stayed within the admission estimate.
    pub within_estimate: bool,
    /// Size of the state database at the end (MiB).
    pub state_mib: f64,
}

fn coord_err(e: impl std::fmt::Display) -> LabError {
    LabError::Other(format!("bench coordinator --job-scenes: {e}"))
}

fn open(state: &Path, root: &Path, clock: &FakeClock) -> Result<Coordinator> {
    let roots = AllowedRoots::new(&[Location::Local(root.to_path_buf())]).map_err(coord_err)?;
    Coordinator::open(state, Arc::new(clock.clone()), Limits::default(), roots).map_err(coord_err)
}

/// Runs the job of `scenes` scenes under `dir` (its state and output; removed by the caller).
pub fn job_memory(dir: &Path, scenes: u64, scenes_per_task: u32) -> Result<JobMemoryBench> {
    let out = dir.join("out");
    let state = dir.join("state");
    let toml = format!(
        "out = {:?}\npreset = \"smoke\"\n[tasks]\nscenes_per_task = {scenes_per_task}\n\
         [generation.tower]\nscenes_per_param = {scenes}\nparams = [3]\n\
         [generation.clutter]\nscenes_per_param = 0\n[generation.jenga]\nscenes_per_param = 0\n",
        out.display().to_string()
    );
    let spec = JobSpec::parse_resolved("bench job", &toml).map_err(coord_err)?;
    let estimate = Job::memory_estimate(&spec);
    // One real label record of scene 0: copied for every scene.
    let template = farm_worker::task_run::run_label(&spec.generation, 0, 1, 1)
        .map_err(coord_err)?
        .outcomes
        .into_iter()
        .next()
        .ok_or_else(|| coord_err("the template scene has no outcome"))?;
    let base_rss_mib = super::rss_mib();
    let clock = FakeClock::default();
    let mut c = open(&state, dir, &clock)?;
    let (job, _) = c.submit(spec, false, 1).map_err(coord_err)?;
    let worker = c
        .register(PROTOCOL_VERSION, "bench", 1)
        .map_err(coord_err)?;

    let t = Instant::now();
    let mut scenarios = 0u64;
    let mut plan_s = 0.0;
    loop {
        let Some(l) = c.lease(worker).map_err(coord_err)? else {
            break;
        };
        let TaskDoc::Label { first, count, .. } = l.doc else {
            // Phase 2 has begun: hand the lease back by letting it lapse.
            break;
        };
        let outcomes: Vec<SceneOutcome> = (first..first + count)
            .map(|i| synthetic(&template, i))
            .collect();
        scenarios += outcomes
            .iter()
            .map(|o| match o {
                SceneOutcome::Labelled { scenarios, .. } => scenarios.len() as u64,
                SceneOutcome::Rejected { .. } => 0,
            })
            .sum::<u64>();
        let last = first + count == scenes;
        let tc = Instant::now();
        let done = c
            .complete(
                worker,
                l.job,
                l.grant.task,
                l.grant.lease,
                Ok(TaskResult::Label(LabelResult { outcomes })),
            )
            .map_err(coord_err)?;
        if last {
            plan_s = tc.elapsed().as_secs_f64();
        }
        if let Completion::Refused(r) = done {
            return Err(coord_err(format!("label result refused: {r}")));
        }
        if last {
            break;
        }
    }
    let label_s = t.elapsed().as_secs_f64() - plan_s;
    let planned_rss_mib = super::rss_mib();

    drop(c);
    let t = Instant::now();
    let mut c = open(&state, dir, &clock)?;
    let restart_s = t.elapsed().as_secs_f64();
    let restarted_rss_mib = super::rss_mib();
    let worker = c
        .register(PROTOCOL_VERSION, "bench", 1)
        .map_err(coord_err)?;

    let t = Instant::now();
    let (mut shards, mut doc_s, mut summary_s) = (0u64, 0.0, 0.0);
    loop {
        let tl = Instant::now();
        let Some(l) = c.lease(worker).map_err(coord_err)? else {
            break;
        };
        doc_s += tl.elapsed().as_secs_f64();
        let TaskDoc::Shard { tmp, task, .. } = l.doc else {
            return Err(coord_err("a label task leased in phase 2"));
        };
        let tmp = tmp
            .as_local()
            .ok_or_else(|| coord_err("the bench's output is local"))?
            .to_path_buf();
        let bytes = format!("{} {}\n", task.path, task.scenarios()).into_bytes();
        if let Some(parent) = tmp.parent() {
            std::fs::create_dir_all(parent).map_err(coord_err)?;
        }
        std::fs::write(&tmp, &bytes).map_err(coord_err)?;
        let sha256 = farm_dataset::sha256_file(&tmp).map_err(coord_err)?;
        let positives = task
            .scenes
            .iter()
            .flat_map(|s| &s.labels)
            .filter(|l| l.agnostic.stable)
            .count() as u64;
        let r = ShardResult {
            bytes: bytes.len() as u64,
            sha256,
            scenarios: task.scenarios() as u64,
            positives,
        };
        match c
            .complete(
                worker,
                l.job,
                l.grant.task,
                l.grant.lease,
                Ok(TaskResult::Shard(r)),
            )
            .map_err(coord_err)?
        {
            Completion::Publish(p) => {
                let done = effects::run(Effect::PublishShard(*p));
                let ta = Instant::now();
                if let Some(reason) = c.apply(done).map_err(coord_err)? {
                    return Err(coord_err(format!("shard refused: {reason}")));
                }
                summary_s = ta.elapsed().as_secs_f64();
            }
            Completion::Refused(r) => return Err(coord_err(format!("shard refused: {r}"))),
            Completion::Committed => {}
        }
        shards += 1;
    }
    let shard_s = t.elapsed().as_secs_f64();
    let t = Instant::now();
    c.tick().map_err(coord_err)?;
    c.run_effects_inline().map_err(coord_err)?;
    let finalize_s = t.elapsed().as_secs_f64();
    check_finished(&c, job)?;
    let peak = super::peak_rss_mib();
    let above = (peak - base_rss_mib).max(0.0) * 1024.0 * 1024.0;
    let state_mib = std::fs::read_dir(&state)
        .map_err(coord_err)?
        .filter_map(|e| e.ok()?.metadata().ok())
        .map(|m| m.len() as f64)
        .sum::<f64>()
        / (1024.0 * 1024.0);
    Ok(JobMemoryBench {
        scenes,
        scenes_per_task,
        scenarios,
        shards,
        estimate_mib: estimate as f64 / (1024.0 * 1024.0),
        base_rss_mib,
        label_s,
        plan_s,
        planned_rss_mib,
        restart_s,
        restarted_rss_mib,
        shard_s,
        doc_ms: 1000.0 * doc_s / shards.max(1) as f64,
        summary_s,
        finalize_s,
        peak_rss_mib: peak,
        peak_bytes_per_scene: above / scenes.max(1) as f64,
        within_estimate: above <= estimate as f64,
        state_mib,
    })
}

fn check_finished(c: &Coordinator, job: JobId) -> Result<()> {
    let s = c.status(job).map_err(coord_err)?;
    if s.state != farm_rpc::view::JobStateName::Finished {
        return Err(coord_err(format!(
            "the job ended {:?}: {}",
            s.state, s.error
        )));
    }
    Ok(())
}

/// The template's record for scene `i`: its id and ordinal, and each scenario stable with a
/// probability that varies by scene (so the split search has strata to balance).
fn synthetic(template: &SceneOutcome, i: u64) -> SceneOutcome {
    let mut o = template.clone();
    let mut r = Stream::from_words(&[i, 0x6a0b]);
    let p = 0.3 + 0.4 * r.uniform();
    if let SceneOutcome::Labelled {
        scene, scenarios, ..
    } = &mut o
    {
        scene.id = SceneId(i);
        scene.key.ordinal = i as u32;
        for l in scenarios {
            l.scene = SceneId(i);
            l.key.ordinal = i as u32;
            l.agnostic.stable = r.uniform() < p;
        }
    }
    o
}
