//! The labeller's speed techniques (`LabelConfig::speed`; docs/labels.md "Speed"): freeze the
//! blocks a deletion cannot reach, stop an experiment once the scene is at rest again, and run
//! a rollout only until its verdict is decided ([`Until`]); what they changed in the labels:
//! docs/benchmarks.md "Labelling speed".

use std::collections::HashSet;

use rapier3d::prelude::*;

use super::world::{max_corner_distance, touches, SimWorld};
use farm_plan::config::PhysicsConfig;

/// The blocks frozen for one experiment: fixed bodies, so the solver skips them and their
/// contacts with each other.
pub(crate) struct Frozen {
    colliders: HashSet<ColliderHandle>,
    /// Every pair with a frozen collider that touched when they were frozen.
    known: HashSet<(ColliderHandle, ColliderHandle)>,
    /// The free blocks touching a frozen one, with their corners when it was frozen: one that
    /// moves would push the frozen block it rests on or beside.
    partners: Vec<(usize, [Vector; 8], Vector)>,
}

/// A free block touching a frozen one may move this far (m) before the freeze is called off:
/// a tenth of the deletion threshold, a hundred times a settled tower's jitter.
const PARTNER_SLACK_M: f64 = 0.0005;

/// ... or change its velocity by this much (m/s): a tenth of the deletion's velocity threshold.
/// A block struck from above while it rests on a frozen one is jolted more than on a free one
/// (a tower's deletions: its effect mask changed without this).
const PARTNER_SLACK_MPS: f32 = 0.008;

impl Frozen {
    /// Nothing frozen.
    pub(crate) fn none() -> Self {
        Frozen {
            colliders: HashSet::new(),
            known: HashSet::new(),
            partners: Vec::new(),
        }
    }

    /// Freezes, in `sim`, every block that lies wholly below `target`'s lowest corner and is
    /// more than `hops` contacts from it (a deletion: one, since it only unloads the blocks
    /// under the target). Nothing is frozen when `on` is false.
    pub(crate) fn below(sim: &mut SimWorld, target: usize, hops: usize, on: bool) -> Self {
        let mut frozen = Frozen::none();
        if !on || !sim.has(target) {
            return frozen;
        }
        let bottom = |sim: &SimWorld, i: usize| {
            sim.corners(i)
                .iter()
                .map(|c| c.z)
                .fold(f32::INFINITY, f32::min)
        };
        let top = |sim: &SimWorld, i: usize| {
            sim.corners(i)
                .iter()
                .map(|c| c.z)
                .fold(f32::NEG_INFINITY, f32::max)
        };
        let floor = bottom(sim, target);
        let mut reach: HashSet<usize> = HashSet::from([target]);
        for _ in 0..hops {
            let next: Vec<usize> = reach.iter().flat_map(|&i| sim.touching(i)).collect();
            reach.extend(next);
        }
        let chosen: Vec<usize> = (0..sim.len())
            .filter(|&i| sim.has(i) && !reach.contains(&i) && top(sim, i) < floor)
            .collect();
        for &i in &chosen {
            frozen.colliders.extend(sim.block_colliders(i));
        }
        for &c in &frozen.colliders {
            for pair in sim.world.contact_pairs_with(c).filter(|p| touches(p)) {
                frozen.known.insert((pair.collider1, pair.collider2));
            }
        }
        let mut partners: Vec<usize> = chosen
            .iter()
            .flat_map(|&i| sim.touching(i))
            .filter(|j| !chosen.contains(j) && *j != target)
            .collect();
        partners.sort_unstable();
        partners.dedup();
        frozen.partners = partners
            .into_iter()
            .map(|j| (j, sim.corners(j), sim.linvel(j)))
            .collect();
        for &i in &chosen {
            sim.fix(i);
        }
        frozen
    }

    /// Whether a block that touched a frozen one has moved or been jolted, or one touches it
    /// that did not when it was frozen: the frozen block would have answered, so the experiment must be run
    /// again with nothing frozen. (Rapier's pairs are no sign of nearness: its broad phase pairs blocks
    /// centimetres apart.)
    pub(crate) fn breached(&self, sim: &SimWorld) -> bool {
        let pushed = self.partners.iter().any(|(j, start, v0)| {
            !sim.has(*j)
                || max_corner_distance(start, &sim.corners(*j)) > PARTNER_SLACK_M
                || (sim.linvel(*j) - *v0).length() > PARTNER_SLACK_MPS
        });
        pushed
            || self.colliders.iter().any(|&c| {
                sim.world
                    .contact_pairs_with(c)
                    .filter(|p| touches(p))
                    .any(|pair| {
                        let other = if pair.collider1 == c {
                            pair.collider2
                        } else {
                            pair.collider1
                        };
                        !self.colliders.contains(&other)
                            && !self.known.contains(&(pair.collider1, pair.collider2))
                            && sim.is_block_collider(other)
                    })
            })
    }

    /// True when nothing is frozen.
    pub(crate) fn is_empty(&self) -> bool {
        self.colliders.is_empty()
    }
}

/// Counts consecutive calm steps: the scene is at rest again once every block that can still
/// move has stayed under the settle thresholds (`PhysicsConfig::settle_speed_mps`, `…_spin_radps`)
/// for the settle window.
pub(crate) struct RestWatch {
    window: usize,
    calm: usize,
    speed: f64,
    spin: f64,
    on: bool,
}

impl RestWatch {
    /// A watch that never fires when `on` is false.
    pub(crate) fn new(physics: &PhysicsConfig, on: bool) -> Self {
        RestWatch {
            window: physics.steps_for(physics.settle_window_s).max(1),
            calm: 0,
            speed: physics.settle_speed_mps,
            spin: physics.settle_spin_radps,
            on,
        }
    }

    /// Feeds one step: the largest speed and spin of the blocks that may still move, and
    /// whether the experiment's own drive is over (the deleted block is gone; the pulled one
    /// touches nothing). True once the experiment may stop.
    pub(crate) fn at_rest(
        &mut self,
        (lin, ang): (f64, f64),
        drive_over: impl FnOnce() -> bool,
    ) -> bool {
        if lin < self.speed && ang < self.spin && drive_over() {
            self.calm += 1;
        } else {
            self.calm = 0;
        }
        self.on && self.calm >= self.window
    }
}

/// How far an experiment runs.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Until {
    /// To the end of its window (or rest, with `LabelConfig::speed`): the nominal label, with
    /// its magnitudes.
    End,
    /// Until its verdict is decided: an ensemble rollout, which keeps only safe or not.
    Verdict,
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::physics::world::tests::stack3;
    use farm_schemas::{Block, JENGA_BLOCK_SIZE};

    #[test]
    fn a_block_landing_next_to_a_frozen_one_breaches_the_freeze() {
        let p = PhysicsConfig::default();
        let mut scene = stack3();
        let h = JENGA_BLOCK_SIZE[2];
        // A lone block on the table 12 cm off, below the top block and touching nothing.
        scene.blocks.push(Block::new(
            JENGA_BLOCK_SIZE,
            [0.12, 0.0, h / 2.0],
            [1.0, 0.0, 0.0, 0.0],
        ));
        let mut sim = SimWorld::build(&scene, &p);
        for _ in 0..p.steps_for(0.5) {
            sim.step();
        }
        // From the top block, one hop reaches the middle one: the bottom and the lone block
        // are frozen.
        let frozen = Frozen::below(&mut sim, 2, 1, true);
        assert_eq!(frozen.colliders.len(), 2);
        assert!(Frozen::below(&mut sim.fork(), 2, 1, false).is_empty());
        for _ in 0..20 {
            sim.step();
            assert!(!frozen.breached(&sim), "nothing moved yet");
        }
        // The top block knocked off towards the lone one slides into it.
        sim.launch(2, 1.5);
        let breached = (0..p.steps_for(1.0)).any(|_| {
            sim.step();
            frozen.breached(&sim)
        });
        assert!(
            breached,
            "the slid block reached the frozen one unnoticed: at {:?}",
            sim.pose(2).translation
        );
    }

    #[test]
    fn rest_is_the_settle_window_of_calm_after_the_drive() {
        let p = PhysicsConfig::default();
        let window = p.steps_for(p.settle_window_s);
        let mut watch = RestWatch::new(&p, true);
        let calm = (p.settle_speed_mps / 2.0, p.settle_spin_radps / 2.0);
        assert!(
            (0..window * 2).all(|_| !watch.at_rest(calm, || false)),
            "drive on"
        );
        assert!((1..window).all(|_| !watch.at_rest(calm, || true)));
        assert!(watch.at_rest(calm, || true));
        assert!(
            !watch.at_rest((p.settle_speed_mps * 2.0, 0.0), || true),
            "moving again"
        );
        let mut off = RestWatch::new(&p, false);
        assert!((0..window * 3).all(|_| !off.at_rest(calm, || true)));
    }
}
