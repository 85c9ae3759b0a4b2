//! Judging one target of a settled scene: the 5 × 3 pulls with the load-share rule and the
//! friction-skew check, as full labels ([`skill_labels`]) or as the bare verdicts an ensemble
//! rollout needs ([`skill_verdicts`]); one drag rule for both.

use farm_plan::config::{LabelConfig, PhysicsConfig};
use farm_schemas::{Direction, DirectionLabel, ExtractionOutcome, Friction, SkillLabels};

use super::extract::{extract_and_measure, extract_skewed, extraction_verdict, held_load_shares};
use super::world::SimWorld;

/// The load-share rule's shares for `target`, per friction (they do not depend on the
/// direction); empty with the rule off.
fn load_shares(
    settled: &SimWorld,
    target: usize,
    physics: &PhysicsConfig,
    label: &LabelConfig,
) -> Vec<Vec<(u32, f64)>> {
    match label.load_share_cut() {
        Some(_) => Friction::ALL
            .iter()
            .map(|&f| held_load_shares(settled, target, label.mu(f), physics))
            .collect(),
        None => Vec::new(),
    }
}

/// The load-share rule on one pull: the blocks the held target carries at least the cut of
/// and that the pull would drag far enough to count (the drag gate: μ × share × travel at
/// least `min_drag_work_m`), dragged whatever they moved, and the largest share among the
/// blocks the gate lets through (0 when it lets none); `None` where the rule does not apply,
/// because it is off or the pull is a lift (lifting carries what rests on the target whatever
/// its share).
fn drag(
    settled: &SimWorld,
    target: usize,
    label: &LabelConfig,
    shares: &[Vec<(u32, f64)>],
    direction: Direction,
    friction: Friction,
) -> Option<(Vec<u32>, f64)> {
    let cut = label.load_share_cut()?;
    let s = shares.get(friction as usize)?;
    if direction == Direction::Up {
        return None;
    }
    let [ux, uy, _] = direction.unit();
    let mu = label.mu(friction);
    let (mut dragged, mut top) = (Vec::new(), 0.0_f64);
    for &(j, v) in s {
        let travel = settled
            .travel_under(j as usize, target, [ux, uy])
            .min(label.extraction.distance_m);
        if mu * v * travel < label.load_share.min_drag_work_m {
            continue;
        }
        top = top.max(v);
        if v >= cut {
            dragged.push(j);
        }
    }
    Some((dragged, top))
}

/// Whether each of the 5 directions × 3 frictions (direction-major) that `wanted` asks for is
/// safe for `target` (`None` where not asked), each decided as cheaply as its verdict allows
/// (an ensemble rollout): a sideways pull the load-share rule already calls unsafe is not
/// simulated, and a pull stops once a block is clearly displaced (`extraction_verdict`). No
/// friction-skew runs: they only mark labels borderline. `None` if a simulation blew up.
pub(crate) fn skill_verdicts(
    settled: &SimWorld,
    target: usize,
    physics: &PhysicsConfig,
    label: &LabelConfig,
    wanted: &[bool],
) -> Option<Vec<Option<bool>>> {
    debug_assert_eq!(wanted.len(), Direction::ALL.len() * Friction::ALL.len());
    let pulls = || {
        Direction::ALL
            .into_iter()
            .flat_map(|d| Friction::ALL.map(|f| (d, f)))
            .zip(wanted)
    };
    // The holds are only worth running for a sideways pull that is asked for.
    let sideways = pulls().any(|((d, _), &w)| w && d != Direction::Up);
    let shares = if sideways {
        load_shares(settled, target, physics, label)
    } else {
        Vec::new()
    };
    let mut out = Vec::with_capacity(wanted.len());
    for ((direction, friction), &w) in pulls() {
        if !w {
            out.push(None);
            continue;
        }
        let dragged = drag(settled, target, label, &shares, direction, friction)
            .is_some_and(|(blocks, _)| !blocks.is_empty());
        let mu = label.mu(friction);
        out.push(Some(
            !dragged && extraction_verdict(settled, target, direction, mu, physics, label)?,
        ));
    }
    Some(out)
}

/// The 5 directions × 3 frictions for one target.
pub fn skill_labels(
    settled: &SimWorld,
    target: usize,
    physics: &PhysicsConfig,
    label: &LabelConfig,
) -> Option<SkillLabels> {
    let shares = load_shares(settled, target, physics, label);
    let mut directions = Vec::with_capacity(Direction::ALL.len());
    for direction in Direction::ALL {
        let mut outcomes = Vec::with_capacity(Friction::ALL.len());
        for friction in Friction::ALL {
            let mu = label.mu(friction);
            let mut m = extract_and_measure(settled, target, direction, mu, physics, label)?;
            let load_share =
                drag(settled, target, label, &shares, direction, friction).map(|(blocks, top)| {
                    m.effect.extend(blocks);
                    m.effect.sort_unstable();
                    m.effect.dedup();
                    top
                });
            let mut skewed = Vec::with_capacity(2);
            for pair in label.skewed_frictions(mu) {
                let s = extract_skewed(settled, target, direction, pair, physics, label)?;
                skewed.push(s.max_displacement_m);
            }
            let mut outcome = ExtractionOutcome {
                friction,
                mu,
                safe: m.effect.is_empty(),
                max_displacement_m: m.max_displacement_m,
                borderline: false,
                effect: m.effect,
                skewed_displacement_m: <[f64; 2]>::try_from(skewed).ok(),
                load_share,
                p_safe: None,
            };
            outcome.borderline = label.extraction_in_band(&outcome)
                || !outcome.skew_robust(label.extraction.threshold_m);
            outcomes.push(outcome);
        }
        let continuous = outcomes.iter().filter(|o| o.safe).count() as f64 / outcomes.len() as f64;
        directions.push(DirectionLabel {
            direction,
            outcomes,
            continuous,
        });
    }
    Some(SkillLabels { directions })
}
