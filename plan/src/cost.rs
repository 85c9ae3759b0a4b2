//! What one label task asks of a worker, estimated from the spec alone: simulated rigid-body
//! steps, weighted by the blocks each step moves and the solver iterations it runs. The
//! coordinator refuses a spec whose task would cost more than [`max_task_cost`] at submit,
//! naming the field that drives it; per-field ranges (`config::PhysicsConfig::validate`,
//! `config::LabelConfig::validate`) already bound each factor alone.

use crate::config::{SkillMode, LOAD_SHARE_HOLD_S};
use crate::error::{PlanError, Result};
use crate::job_spec::ResolvedSpec;
use crate::spec::{GenSpec, Preset};

/// Extraction directions × frictions the skill labels run per target (thesis §4.1.2).
const PULLS_PER_TARGET: f64 = 15.0;

/// How many times the costliest default task ([`reference_task_cost`]) a task may cost: a
/// spec may raise fidelity a good way (a step four times finer and four times the solver
/// iterations together is 16×) but not ask for the effectively endless.
pub const MAX_TASK_COST_FACTOR: f64 = 64.0;

/// The costliest task of the built-in presets at default settings: the thesis preset's skill
/// labels on a Jenga scene of 24 layers (72 blocks, the most any spec may ask for), four
/// scenes per task.
pub fn reference_task_cost() -> f64 {
    let mut g = Preset::Thesis.spec();
    g.label.skill_mode = SkillMode::All;
    4.0 * scene_cost(&g, 72)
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

/// Cost of labelling one scene of `blocks` blocks: settling, then per target a deletion
/// window and (with skill labels) the pulls, each step moving every block.
pub fn scene_cost(g: &GenSpec, blocks: u32) -> f64 {
    let p = &g.physics;
    let l = &g.label;
    let steps = |s: f64| (s / p.dt_s).max(1.0);
    let n = f64::from(blocks);
    let mut per_target = steps(l.agnostic_duration_s);
    if l.skill_mode != SkillMode::Off {
        let mut pull = steps(l.extraction_duration_s());
        if l.load_share_margin > 0.0 {
            pull += steps(LOAD_SHARE_HOLD_S);
        }
        // The friction-skew check runs every pull twice more.
        let runs = if l.friction_skew > 0.0 { 3.0 } else { 1.0 };
        per_target += PULLS_PER_TARGET * runs * pull;
    }
    p.solver_iterations as f64 * n * (steps(p.settle_max_s) + n * per_target)
}

/// Estimated cost of one label task of `spec`.
pub fn task_cost(spec: &ResolvedSpec) -> f64 {
    let g = &spec.generation;
    f64::from(spec.tasks.scenes_per_task) * scene_cost(g, max_blocks(g))
}

/// Refuses a spec whose label task would cost more than [`max_task_cost`], naming the field
/// that raised it most above its default.
pub fn check(spec: &ResolvedSpec, path: &str) -> Result<()> {
    let cost = task_cost(spec);
    let (max, reference) = (max_task_cost(), reference_task_cost());
    if cost <= max {
        return Ok(());
    }
    let g = &spec.generation;
    let d = Preset::Thesis.spec();
    let ratios = [
        (
            "tasks.scenes_per_task",
            f64::from(spec.tasks.scenes_per_task) / 4.0,
        ),
        ("generation.physics.dt_s", d.physics.dt_s / g.physics.dt_s),
        (
            "generation.physics.solver_iterations",
            g.physics.solver_iterations as f64 / d.physics.solver_iterations as f64,
        ),
        (
            "generation.physics.settle_max_s",
            g.physics.settle_max_s / d.physics.settle_max_s,
        ),
        (
            "generation.label.agnostic_duration_s",
            g.label.agnostic_duration_s / d.label.agnostic_duration_s,
        ),
        (
            "generation.label.extraction_accel_mps2",
            g.label.extraction_duration_s() / d.label.extraction_duration_s(),
        ),
    ];
    let field = ratios
        .iter()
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

    #[test]
    fn the_cost_grows_with_steps_blocks_and_skill_labels() {
        let g = Preset::Thesis.spec();
        assert!(scene_cost(&g, 20) > 3.0 * scene_cost(&g, 10));
        let mut skill = g.clone();
        skill.label.skill_mode = SkillMode::All;
        assert!(
            scene_cost(&skill, 10)
                > 10.0
                    * scene_cost(
                        &{
                            let mut off = g.clone();
                            off.label.skill_mode = SkillMode::Off;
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
