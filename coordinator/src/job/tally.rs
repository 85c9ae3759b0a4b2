//! What a running job keeps of each labelled scene: its kind, parameter and per-scenario
//! stability, 24 bytes a scene and a bit a scenario (docs/benchmarks.md, "Coordinator
//! memory"). The split and shard planners read it ([`Scenarios`]); the scenes and labels
//! themselves stay in the state database until a shard task is leased.

use farm_plan::split::slots::Scenarios;
use farm_plan::SceneOutcome;
use farm_schemas::{SceneId, SceneKind};

use crate::error::{CoordError, Result};

#[derive(Debug, Clone, Copy, Default)]
struct SceneTally {
    /// First bit of its scenarios' stability in [`Tally::bits`].
    bit: u64,
    param: u32,
    scenarios: u32,
    stable: u32,
    kind: u8,
    set: bool,
}

/// Per-scene tallies of a job whose scenes are `0..n`, indexed by scene id.
#[derive(Debug, Clone, Default)]
pub struct Tally {
    scenes: Vec<SceneTally>,
    bits: Vec<u64>,
    nbits: u64,
}

fn kind_code(k: SceneKind) -> u8 {
    SceneKind::ALL.iter().position(|x| *x == k).unwrap_or(0) as u8
}

impl Tally {
    /// Room for scenes `0..n`, none labelled.
    pub fn new(n: u64) -> Result<Self> {
        let n = usize::try_from(n)
            .map_err(|_| CoordError::request("generation", format!("{n} scenes")))?;
        Ok(Tally {
            scenes: vec![SceneTally::default(); n],
            bits: Vec::new(),
            nbits: 0,
        })
    }

    /// Records a committed scene outcome (a rejected scene takes no part in the split). Its
    /// scenarios must be its blocks in order, as the labeller makes them: target `i` at `i`.
    pub fn add(&mut self, o: &SceneOutcome) -> Result<()> {
        self.check(o)?;
        let id = o.id().0;
        let bad = |m: String| CoordError::request("result", m);
        let Some(t) = usize::try_from(id)
            .ok()
            .and_then(|i| self.scenes.get_mut(i))
        else {
            return Err(bad(format!("scene {id} is outside the job")));
        };
        let key = o.key();
        *t = SceneTally {
            bit: self.nbits,
            param: key.param,
            kind: kind_code(key.kind),
            set: true,
            ..SceneTally::default()
        };
        let SceneOutcome::Labelled { scenarios, .. } = o else {
            return Ok(());
        };
        let count = u32::try_from(scenarios.len())
            .map_err(|_| bad(format!("scene {id}: {} scenarios", scenarios.len())))?;
        t.scenarios = count;
        for l in scenarios {
            let (word, bit) = ((self.nbits / 64) as usize, self.nbits % 64);
            if word == self.bits.len() {
                self.bits.push(0);
            }
            if l.agnostic.stable {
                self.bits[word] |= 1 << bit;
                t.stable += 1;
            }
            self.nbits += 1;
        }
        Ok(())
    }

    /// Whether `o` may be added: a scene of the job not yet recorded, its labels its blocks in
    /// order (target `i` at `i`).
    pub fn check(&self, o: &SceneOutcome) -> Result<()> {
        let id = o.id().0;
        let bad = |m: String| CoordError::request("result", m);
        let n = self.scenes.len();
        if usize::try_from(id).map_or(true, |i| i >= n) {
            return Err(bad(format!("scene {id} is outside the job's {n} scenes")));
        }
        if self.is_set(o.id()) {
            return Err(bad(format!("scene {id} is labelled twice")));
        }
        if let SceneOutcome::Labelled { scenarios, .. } = o {
            for (i, l) in scenarios.iter().enumerate() {
                if l.target as usize != i || l.scene.0 != id {
                    return Err(bad(format!(
                        "scene {id}: label {i} is of scene {} target {}, expected target {i} of scene {id}",
                        l.scene.0, l.target
                    )));
                }
            }
        }
        Ok(())
    }

    /// True once a scene's outcome is recorded.
    pub fn is_set(&self, id: SceneId) -> bool {
        usize::try_from(id.0)
            .ok()
            .and_then(|i| self.scenes.get(i))
            .is_some_and(|t| t.set)
    }

    /// The kind and parameter of a scene's key.
    pub fn key(&self, slot: usize) -> (SceneKind, u32) {
        let t = self.scenes.get(slot).copied().unwrap_or_default();
        (
            SceneKind::ALL[usize::from(t.kind) % SceneKind::ALL.len()],
            t.param,
        )
    }

    fn stable_bit(&self, b: u64) -> bool {
        self.bits
            .get((b / 64) as usize)
            .is_some_and(|w| w >> (b % 64) & 1 == 1)
    }
}

impl Scenarios for Tally {
    fn slots(&self) -> usize {
        self.scenes.len()
    }

    fn id(&self, slot: usize) -> SceneId {
        SceneId(slot as u64)
    }

    fn counts(&self, slot: usize) -> (u32, u32) {
        self.scenes
            .get(slot)
            .map_or((0, 0), |t| (t.stable, t.scenarios))
    }

    fn each(&self, slot: usize, f: &mut dyn FnMut(u32, bool)) {
        let Some(t) = self.scenes.get(slot) else {
            return;
        };
        for i in 0..t.scenarios {
            f(i, self.stable_bit(t.bit + u64::from(i)));
        }
    }
}
