//! What one label task asks of a worker, estimated from the spec alone: simulated rigid-body
//! steps, weighted by the blocks each step moves and the solver iterations it runs. The
//! coordinator refuses a spec whose task would cost more than [`max_task_cost`] at submit,
//! naming the field that drives it; per-field ranges (`config::PhysicsConfig::validate`,
//! `config::LabelConfig::validate`) already bound each factor alone.

use crate::config::{SkillMode, LOAD_SHARE_HOLD_S, REFEREE_SETTLE_S, REFEREE_TIMESTEP_S};
use crate::error::{PlanError, Result};
use crate::job_spec::ResolvedSpec;
use crate::spec::{GenSpec, Preset};

/// Extraction directions × frictions the skill labels run per target (thesis §4.1.2).
const PULLS_PER_TARGET: f64 = 15.0;

/// Frictions the referee's untouched-scene check and load-share hold run at, per target.
const FRICTIONS: f64 = 3.0;

/// How many times the costliest default task ([`reference_task_cost`]) a task may cost: a
/// spec may raise fidelity a good way (a step four times finer and four times the solver
/// iterations together is 16×) but not ask for the effectively endless.
pub const MAX_TASK_COST_FACTOR: f64 = 64.0;

/// The costliest task of the built-in presets at default settings, without the ensemble: the
/// thesis preset's largest scenes (Jenga of 8 layers), every target with skill labels, four
/// scenes per task.
pub fn reference_task_cost() -> f64 {
    let mut g = Preset::Thesis.spec();
    g.label.extraction.skill_mode = SkillMode::All;
    // The nominal labelling: the bound must not grow with the presets' ensemble.
    g.label.ensemble.rollouts = 0;
    4.0 * scene_cost(&g, max_blocks(&g))
}

/// The most a label task may cost (block-step-iterations).
pub fn max_task_cost() -> f64 {
    MAX_TASK_COST_FACTOR * reference_task_cost()
}

/// Most blocks a scene of this spec can have (a Jenga layer holds three).
pub fn max_blocks(g: &GenSpec) -> u32 {
    let top = |k: &crate::spec::KindSpec| k.params.iter().copied().max().unwrap_or(0);
    let jenga = if g.jenga.scenes_per_param > 0 {
        top(&g.jenga).saturating_mul(3)
    } else {
        0
    };
    let live = |k: &crate::spec::KindSpec| if k.scenes_per_param > 0 { top(k) } else { 0 };
    live(&g.tower).max(live(&g.clutter)).max(jenga)
}

/// The simulated steps one scene's labels run, experiment by experiment, as the labeller runs
/// them (`farm_worker::label::label_source`: settle, label, ensemble, referee): each step moves every block of the scene. Windows
/// are counted whole: the speed techniques that end one early are not a bound.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SceneWork {
    /// Settling the generated scene, once.
    pub settle: f64,
    /// Per target: the deletion window, at the deletion's own step (`label.deletion.step_s`).
    pub deletion: f64,
    /// Per target: the 15 pulls (each run three times under the friction-skew check), with
    /// the load-share hold before each friction's pulls.
    pub pulls: f64,
    /// Per target and rollout of the label ensemble: a deletion and (with skill labels) the 15
    /// pulls and holds on a perturbed copy of the scene, after settling that copy once.
    pub rollout_per_target: f64,
    /// Settles of the perturbed copies (one per rollout).
    pub rollout_settles: f64,
    /// The MuJoCo referee (cross-checked scenes): its rest, then per target a deletion, the
    /// untouched scene and the hold at each friction, and the 15 pulls (three runs under the
    /// skew check), at the referee's step. Counted for every scene of a task that has any
    /// cross-checked scenes.
    pub referee_settle: f64,
    /// Per target, in the referee.
    pub referee_per_target: f64,
}

impl SceneWork {
    /// The work `g` asks of one scene (the weight of its blocks and iterations is applied by
    /// [`scene_cost`]).
    pub fn of(g: &GenSpec) -> SceneWork {
        let p = &g.physics;
        let l = &g.label;
        let steps = |s: f64, dt: f64| (s / dt).max(1.0);
        let deletion = steps(l.deletion.duration_s, l.deletion_physics(p).dt_s);
        let skill = l.extraction.skill_mode != SkillMode::Off;
        let runs = if l.extraction.friction_skew > 0.0 {
            3.0
        } else {
            1.0
        };
        let hold = if l.load_share.margin > 0.0 {
            steps(LOAD_SHARE_HOLD_S, p.dt_s)
        } else {
            0.0
        };
        let pull = steps(l.extraction_duration_s(), p.dt_s);
        let (pulls, rollout_pulls) = if skill {
            (
                PULLS_PER_TARGET * runs * pull + FRICTIONS * hold,
                PULLS_PER_TARGET * pull + FRICTIONS * hold,
            )
        } else {
            (0.0, 0.0)
        };
        let rollouts = f64::from(l.ensemble.rollouts);
        let referee = l.referee.scenes_per_param > 0;
        let r = |s: f64| steps(s, REFEREE_TIMESTEP_S);
        let referee_pull = r(l.extraction_duration_s());
        SceneWork {
            settle: steps(p.settle_max_s, p.dt_s),
            deletion,
            pulls,
            rollout_per_target: rollouts * (deletion + rollout_pulls),
            rollout_settles: rollouts * steps(p.settle_max_s, p.dt_s),
            referee_settle: if referee { r(REFEREE_SETTLE_S) } else { 0.0 },
            referee_per_target: if referee {
                r(l.deletion.duration_s)
                    + if skill {
                        FRICTIONS * (referee_pull + r(LOAD_SHARE_HOLD_S))
                            + PULLS_PER_TARGET * runs * referee_pull
                    } else {
                        0.0
                    }
            } else {
                0.0
            },
        }
    }

    /// Steps of a scene with `targets` targets.
    pub fn steps(&self, targets: f64) -> f64 {
        self.settle
            + self.rollout_settles
            + self.referee_settle
            + targets
                * (self.deletion + self.pulls + self.rollout_per_target + self.referee_per_target)
    }
}

/// Cost of labelling one scene of `blocks` blocks (every block a target): [`SceneWork`]'s
/// steps, each weighted by the blocks it moves and the solver iterations it runs.
pub fn scene_cost(g: &GenSpec, blocks: u32) -> f64 {
    let n = f64::from(blocks);
    g.physics.solver_iterations as f64 * n * SceneWork::of(g).steps(n)
}

/// Estimated cost of one label task of `spec`.
pub fn task_cost(spec: &ResolvedSpec) -> f64 {
    let g = &spec.generation;
    f64::from(spec.tasks.scenes_per_task) * scene_cost(g, max_blocks(g))
}

/// The keys a cost can be blamed on, each with how to put it back to the thesis preset's
/// default (keys as a job spec names them).
type Reset = fn(&mut ResolvedSpec, &GenSpec);
const DRIVERS: [(&str, Reset); 11] = [
    ("tasks.scenes_per_task", |s, _| s.tasks.scenes_per_task = 4),
    ("generation.physics.dt_s", |s, d| {
        s.generation.physics.dt_s = d.physics.dt_s
    }),
    ("generation.physics.solver_iterations", |s, d| {
        s.generation.physics.solver_iterations = d.physics.solver_iterations
    }),
    ("generation.physics.settle_max_s", |s, d| {
        s.generation.physics.settle_max_s = d.physics.settle_max_s
    }),
    ("generation.label.deletion.duration_s", |s, d| {
        s.generation.label.deletion.duration_s = d.label.deletion.duration_s
    }),
    ("generation.label.deletion.step_s", |s, d| {
        s.generation.label.deletion.step_s = d.label.deletion.step_s
    }),
    ("generation.label.extraction.accel_mps2", |s, d| {
        s.generation.label.extraction.accel_mps2 = d.label.extraction.accel_mps2
    }),
    ("generation.label.extraction.distance_m", |s, d| {
        s.generation.label.extraction.distance_m = d.label.extraction.distance_m
    }),
    ("labels.ensemble.rollouts", |s, _| {
        s.generation.label.ensemble.rollouts = 0
    }),
    ("labels.cross_check", |s, _| {
        s.generation.label.referee.scenes_per_param = 0
    }),
    ("labels.friction_skew", |s, _| {
        s.generation.label.extraction.friction_skew = 0.0
    }),
];

/// Refuses a spec whose label task would cost more than [`max_task_cost`], naming the key whose
/// return to its default would cut the cost most.
pub fn check(spec: &ResolvedSpec, path: &str) -> Result<()> {
    let cost = task_cost(spec);
    let (max, reference) = (max_task_cost(), reference_task_cost());
    if cost <= max {
        return Ok(());
    }
    let d = Preset::Thesis.spec();
    let field = DRIVERS
        .iter()
        .map(|(key, reset)| {
            let mut s = spec.clone();
            reset(&mut s, &d);
            (*key, cost / task_cost(&s).max(f64::MIN_POSITIVE))
        })
        .max_by(|a, b| a.1.total_cmp(&b.1))
        .map_or("tasks.scenes_per_task", |r| r.0);
    Err(PlanError::Spec {
        path: path.into(),
        field: field.into(),
        message: format!(
            "a label task would cost about {:.1e} block-steps ({:.0}× the costliest default task), above the limit of {:.1e}: lower this field, or split the work into smaller tasks (docs/operators.md, \"Bounds on compute\")",
            cost,
            cost / reference,
            max
        ),
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::job_spec::JobSpec;

    fn spec(extra: &str) -> ResolvedSpec {
        JobSpec::parse_resolved(
            "job.toml",
            &format!("out = \"/tmp/x\"\npreset = \"thesis\"\n{extra}"),
        )
        .unwrap()
    }

    #[test]
    fn the_presets_fit_and_a_spec_that_multiplies_the_work_is_refused_naming_its_field() {
        for preset in ["smoke", "demo", "thesis"] {
            let s = JobSpec::parse_resolved(
                "job.toml",
                &format!("out = \"/tmp/x\"\npreset = \"{preset}\"\n"),
            )
            .unwrap();
            check(&s, "job.toml").unwrap();
        }
        // Each within its own range, together far past the limit.
        let e = check(
            &spec("[tasks]\nscenes_per_task = 2000\n[generation.physics]\ndt_s = 0.001\n"),
            "job.toml",
        )
        .unwrap_err()
        .to_string();
        assert!(
            e.contains("tasks.scenes_per_task") && e.contains("job.toml"),
            "{e}"
        );
        let e = check(
            &spec("[generation.physics]\ndt_s = 0.00025\nsolver_iterations = 64\n[generation.jenga]\nparams = [24]\n"),
            "job.toml",
        )
        .unwrap_err()
        .to_string();
        assert!(
            e.contains("generation.physics.solver_iterations")
                || e.contains("generation.physics.dt_s"),
            "{e}"
        );
        // A finer step alone is allowed.
        check(&spec("[generation.physics]\ndt_s = 0.001\n"), "job.toml").unwrap();
    }

    fn refused_key(extra: &str) -> String {
        match check(&spec(extra), "job.toml") {
            Err(PlanError::Spec { field, .. }) => field,
            other => panic!("{extra}: expected a refusal, got {other:?}"),
        }
    }

    #[test]
    fn what_the_labeller_runs_besides_the_nominal_labels_is_counted_and_named() {
        // The thesis preset's largest task (Jenga of 8 layers, skill labels on every target):
        // 64 rollouts are 65 labellings of each scene, past 64× the costliest default task.
        let jenga8 = "[generation]\nskill_scenes_per_param = 500\n[generation.label]\nskill_mode = \"all\"\n";
        check(&spec(jenga8), "job.toml").unwrap();
        assert_eq!(
            refused_key(&format!("{jenga8}[labels.ensemble]\nrollouts = 64\n")),
            "labels.ensemble.rollouts"
        );
        // The default ensemble fits.
        check(&spec(&format!("{jenga8}[labels.ensemble]\n")), "job.toml").unwrap();
        // Each experiment raises the estimate by what it runs.
        // Each against the nominal labelling: every preset has the ensemble on.
        let cost = |extra: &str| {
            let off = if extra.contains("[labels.ensemble]") {
                ""
            } else {
                "[labels.ensemble]\nrollouts = 0\n"
            };
            task_cost(&spec(&format!("{jenga8}{extra}{off}")))
        };
        let nominal = cost("");
        let with = |extra: &str| cost(extra) / nominal;
        let r8 = with("[labels.ensemble]\nrollouts = 8\n");
        assert!((8.5..9.01).contains(&r8), "8 rollouts: {r8}");
        // The skew check (which replaces the load-share rule) runs every pull three times.
        let skew = cost("[labels]\nfriction_skew = 0.05\nload_share_margin = 0\n")
            / cost("[labels]\nload_share_margin = 0\n");
        assert!((2.5..3.01).contains(&skew), "{skew}");
        let referee = with("[labels]\ncross_check = 1\n");
        assert!(
            (1.5..3.0).contains(&referee),
            "the referee repeats the experiments: {referee}"
        );
        // A deletion at a finer step than the default 5 ms one costs more.
        let fine_deletion = with("deletion_step_s = 0.00025\n"); // in jenga8's [generation.label]
        assert!(fine_deletion > 1.05, "{fine_deletion}");
    }

    #[test]
    fn the_cost_grows_with_steps_blocks_and_skill_labels() {
        let g = Preset::Thesis.spec();
        assert!(scene_cost(&g, 20) > 3.0 * scene_cost(&g, 10));
        let mut skill = g.clone();
        skill.label.extraction.skill_mode = SkillMode::All;
        assert!(
            scene_cost(&skill, 10)
                > 10.0
                    * scene_cost(
                        &{
                            let mut off = g.clone();
                            off.label.extraction.skill_mode = SkillMode::Off;
                            off
                        },
                        10
                    )
        );
        let mut fine = skill.clone();
        fine.physics.dt_s /= 2.0;
        let r = scene_cost(&fine, 10) / scene_cost(&skill, 10);
        assert!((r - 2.0).abs() < 0.01, "{r}");
    }
}
