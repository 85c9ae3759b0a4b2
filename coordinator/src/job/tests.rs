//! A job's label bookkeeping offline: a result whose labels are not its scenes' blocks in
//! order is refused before anything is counted, and the tallies the planners read hold what
//! was committed.

use super::*;
use farm_plan::JobSpec;
use farm_schemas::{
    AgnosticLabel, ExtractionModel, ScenarioLabel, Scene, SceneId, SceneKey, SceneKind,
};

fn job(dir: &std::path::Path) -> Job {
    let spec = JobSpec::parse_resolved(
        "job.toml",
        &format!(
            "out = {:?}\npreset = \"smoke\"\n[tasks]\nscenes_per_task = 2\n[generation.tower]\nparams = [2]\nscenes_per_param = 4\n[generation.clutter]\nscenes_per_param = 0\n[generation.jenga]\nscenes_per_param = 0\n",
            dir.display().to_string()
        ),
    )
    .unwrap();
    Job::new(spec, 1, 0).unwrap()
}

fn key(i: u64) -> SceneKey {
    SceneKey {
        kind: SceneKind::Tower,
        param: 2,
        ordinal: i as u32,
    }
}

fn labelled(i: u64, targets: &[u32], stable: &[bool]) -> SceneOutcome {
    SceneOutcome::Labelled {
        scene: Scene {
            id: SceneId(i),
            key: key(i),
            name: None,
            blocks: Vec::new(),
        },
        settle_steps: 0,
        scenarios: targets
            .iter()
            .zip(stable)
            .map(|(&target, &stable)| ScenarioLabel {
                scene: SceneId(i),
                key: key(i),
                name: None,
                target,
                num_blocks: targets.len() as u32,
                agnostic: AgnosticLabel {
                    stable,
                    max_corner_displacement_m: 0.0,
                    peak_dv_mps: 0.0,
                    effect: Vec::new(),
                    borderline: false,
                    p_safe: None,
                },
                skill: None,
                extraction: ExtractionModel::default(),
                cross_check: None,
            })
            .collect(),
    }
}

fn result(outcomes: Vec<SceneOutcome>) -> TaskResult {
    TaskResult::Label(LabelResult { outcomes })
}

#[test]
fn labels_out_of_block_order_are_refused_and_nothing_is_counted() {
    let dir = tempfile::tempdir().unwrap();
    let mut j = job(dir.path());
    for bad in [
        vec![
            labelled(0, &[1, 0], &[true, false]),
            labelled(1, &[0, 1], &[true, true]),
        ],
        vec![
            labelled(0, &[0, 1], &[true, false]),
            labelled(1, &[0, 0], &[true, true]),
        ],
    ] {
        let e = j.accept_label(TaskId(1), result(bad)).unwrap_err();
        assert!(e.to_string().contains("expected target"), "{e}");
    }
    assert_eq!(j.labels_committed(), 0);
    assert_eq!(j.tally.counts(0), (0, 0));
    assert_eq!(j.label_stats().scenarios(), 0);

    let good = vec![
        labelled(0, &[0, 1], &[true, false]),
        labelled(1, &[0, 1], &[true, true]),
    ];
    j.accept_label(TaskId(1), result(good)).unwrap();
    assert_eq!(j.labels_committed(), 1);
    assert_eq!((j.tally.counts(0), j.tally.counts(1)), ((1, 2), (2, 2)));
    let mut seen = Vec::new();
    j.tally.each(0, &mut |t, st| seen.push((t, st)));
    assert_eq!(seen, vec![(0, true), (1, false)]);
    assert_eq!(j.label_stats().scenarios(), 4);
    // The same scenes again (a second commit of the task) would count twice: refused.
    let again = vec![
        labelled(0, &[0, 1], &[true, false]),
        labelled(1, &[0, 1], &[true, true]),
    ];
    let e = j.accept_label(TaskId(1), result(again)).unwrap_err();
    assert!(e.to_string().contains("labelled twice"), "{e}");
}
