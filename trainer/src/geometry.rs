//! The geometry-based baselines: labels from the settled poses alone, with no simulation.
//! Support relations come from contacts with the blocks below ([`SupportGraph`]). Three rules
//! read them:
//!
//! - [`deletable`], the farm's *balance rule*: a target is safe to delete when every block
//!   resting on it keeps its balance without it (its centre of mass over the convex hull of
//!   what still supports it). This is the farm's own rule, stronger than the thesis' SEA; it
//!   is what `farm eval`'s "geometry-based (farm balance rule)" row scores.
//! - [`sea_deletable`], the thesis' SEA rule (§5.2.2, scored in §5.3.1's Table 5.2; Kartmann
//!   et al. after Mojtahedzadeh et al.'s static equilibrium analysis): "an object that has an
//!   outward bottom-up or top-down support edge is labeled as negative", i.e. a block is unsafe
//!   to remove when anything rests on it (here on the farm's support graph, not SEA's own).
//! - [`direction_safe`]: safe to pull along a direction when nothing rests on the target and
//!   nothing stands in its path.
//!
//! Owns [`SupportGraph`], [`deletable`], [`sea_deletable`] and [`direction_safe`].

use farm_schemas::{Block, Direction};

/// Largest vertical gap (m) between a block's bottom and a supporter's top that still counts as
/// contact: half the labeller's 5 mm displacement threshold, chosen, not tuned. A block one
/// Jenga layer (15 mm) higher is far outside it; the hand-built towers of the tests and the
/// rule's near-exact deletion labels on true Jenga poses support it (docs/log/results-2026-12.md
/// "The model-free baselines on deletion").
pub const CONTACT_GAP_M: f64 = 0.0025;

/// How far a pulled target travels (m): the labeller's extraction distance.
pub const PULL_DISTANCE_M: f64 = 0.2;

/// A convex polygon in the table plane, counter-clockwise.
type Polygon = Vec<[f64; 2]>;

/// World-frame corners of a block.
fn corners(b: &Block) -> [[f64; 3]; 8] {
    let [w, x, y, z] = b.quaternion;
    let n = (w * w + x * x + y * y + z * z).sqrt().max(1e-12);
    let (w, x, y, z) = (w / n, x / n, y / n, z / n);
    let rot = |v: [f64; 3]| {
        // v' = q v q*, expanded.
        let [vx, vy, vz] = v;
        [
            (1.0 - 2.0 * (y * y + z * z)) * vx
                + 2.0 * (x * y - w * z) * vy
                + 2.0 * (x * z + w * y) * vz,
            2.0 * (x * y + w * z) * vx
                + (1.0 - 2.0 * (x * x + z * z)) * vy
                + 2.0 * (y * z - w * x) * vz,
            2.0 * (x * z - w * y) * vx
                + 2.0 * (y * z + w * x) * vy
                + (1.0 - 2.0 * (x * x + y * y)) * vz,
        ]
    };
    let h = b.size.map(|s| s / 2.0);
    std::array::from_fn(|i| {
        let s = |bit: usize, k: usize| if i & bit == 0 { -h[k] } else { h[k] };
        let r = rot([s(1, 0), s(2, 1), s(4, 2)]);
        [
            b.position[0] + r[0],
            b.position[1] + r[1],
            b.position[2] + r[2],
        ]
    })
}

fn cross(o: [f64; 2], a: [f64; 2], b: [f64; 2]) -> f64 {
    (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0])
}

/// Convex hull (Andrew's monotone chain), counter-clockwise, without repeated points.
fn hull(mut pts: Vec<[f64; 2]>) -> Polygon {
    pts.sort_by(|a, b| a[0].total_cmp(&b[0]).then(a[1].total_cmp(&b[1])));
    pts.dedup_by(|a, b| (a[0] - b[0]).abs() < 1e-12 && (a[1] - b[1]).abs() < 1e-12);
    if pts.len() < 3 {
        return pts;
    }
    let mut h: Vec<[f64; 2]> = Vec::with_capacity(2 * pts.len());
    for pass in 0..2 {
        let start = h.len();
        let iter: Box<dyn Iterator<Item = &[f64; 2]>> = if pass == 0 {
            Box::new(pts.iter())
        } else {
            Box::new(pts.iter().rev())
        };
        for &p in iter {
            while h.len() >= start + 2 && cross(h[h.len() - 2], h[h.len() - 1], p) <= 0.0 {
                h.pop();
            }
            h.push(p);
        }
        h.pop();
    }
    h
}

/// Intersection of two convex counter-clockwise polygons (Sutherland–Hodgman).
fn clip(subject: &Polygon, clipper: &Polygon) -> Polygon {
    let mut out = subject.clone();
    for i in 0..clipper.len() {
        if out.is_empty() {
            break;
        }
        let (a, b) = (clipper[i], clipper[(i + 1) % clipper.len()]);
        let input = std::mem::take(&mut out);
        for j in 0..input.len() {
            let (p, q) = (input[j], input[(j + 1) % input.len()]);
            let (cp, cq) = (cross(a, b, p), cross(a, b, q));
            if cp >= 0.0 {
                out.push(p);
            }
            if (cp >= 0.0) != (cq >= 0.0) {
                let t = cp / (cp - cq);
                out.push([p[0] + t * (q[0] - p[0]), p[1] + t * (q[1] - p[1])]);
            }
        }
    }
    out
}

fn area(p: &Polygon) -> f64 {
    (0..p.len())
        .map(|i| {
            let (a, b) = (p[i], p[(i + 1) % p.len()]);
            a[0] * b[1] - b[0] * a[1]
        })
        .sum::<f64>()
        / 2.0
}

/// Whether `p` lies inside (or on) convex polygon `poly`.
fn inside(poly: &Polygon, p: [f64; 2]) -> bool {
    poly.len() >= 3
        && (0..poly.len()).all(|i| cross(poly[i], poly[(i + 1) % poly.len()], p) >= -1e-12)
}

/// Who rests on whom, from poses.
#[derive(Debug, Clone)]
pub struct SupportGraph {
    /// Per block: the contact regions (table-plane polygons) with each block it rests on.
    supporters: Vec<Vec<(usize, Polygon)>>,
    /// Per block: its contact region with the table, if it stands on it.
    table: Vec<Option<Polygon>>,
    /// Per block: its centre.
    centre: Vec<[f64; 3]>,
    /// Per block: axis-aligned bounds (min, max).
    bounds: Vec<([f64; 3], [f64; 3])>,
}

impl SupportGraph {
    /// Builds the graph of `blocks` (settled poses; the table top at z = 0).
    pub fn new(blocks: &[Block]) -> Self {
        let c: Vec<[[f64; 3]; 8]> = blocks.iter().map(corners).collect();
        let bounds: Vec<([f64; 3], [f64; 3])> = c
            .iter()
            .map(|cs| {
                let mut lo = [f64::INFINITY; 3];
                let mut hi = [f64::NEG_INFINITY; 3];
                for p in cs {
                    for k in 0..3 {
                        lo[k] = lo[k].min(p[k]);
                        hi[k] = hi[k].max(p[k]);
                    }
                }
                (lo, hi)
            })
            .collect();
        let footprint = |i: usize| hull(c[i].iter().map(|p| [p[0], p[1]]).collect());
        let prints: Vec<Polygon> = (0..blocks.len()).map(footprint).collect();
        let mut supporters = vec![Vec::new(); blocks.len()];
        let mut table = vec![None; blocks.len()];
        for i in 0..blocks.len() {
            let bottom = bounds[i].0[2];
            if bottom.abs() <= CONTACT_GAP_M {
                table[i] = Some(prints[i].clone());
            }
            for j in 0..blocks.len() {
                if i == j {
                    continue;
                }
                let top = bounds[j].1[2];
                // j is below i and their faces touch: i's bottom within the gap of j's top, and
                // i's centre above j's (so two side-by-side blocks are not each other's support).
                if (bottom - top).abs() > CONTACT_GAP_M
                    || blocks[i].position[2] <= blocks[j].position[2]
                {
                    continue;
                }
                let region = clip(&prints[i], &prints[j]);
                if region.len() >= 3 && area(&region) > 1e-8 {
                    supporters[i].push((j, region));
                }
            }
        }
        SupportGraph {
            supporters,
            table,
            centre: blocks.iter().map(|b| b.position).collect(),
            bounds,
        }
    }

    /// Blocks that rest directly on `block`.
    pub fn dependents(&self, block: usize) -> Vec<usize> {
        (0..self.supporters.len())
            .filter(|&i| self.supporters[i].iter().any(|(j, _)| *j == block))
            .collect()
    }

    /// Whether `block` keeps its balance with `removed` gone: its centre of mass over the convex
    /// hull of its remaining contact regions. Its own centre, not that of everything resting on
    /// it: a load on a block is shared with the block's neighbours (a Jenga layer carries the
    /// tower above it on three blocks), and moving all of it onto each one calls a full tower's
    /// edge blocks indispensable.
    fn balanced_without(&self, block: usize, removed: usize) -> bool {
        let mut pts: Vec<[f64; 2]> = Vec::new();
        if let Some(t) = &self.table[block] {
            pts.extend(t);
        }
        for (j, region) in &self.supporters[block] {
            if *j != removed {
                pts.extend(region);
            }
        }
        let c = self.centre[block];
        inside(&hull(pts), [c[0], c[1]])
    }
}

/// The farm's balance rule (not the thesis' SEA, which is [`sea_deletable`]): no block resting
/// on `target` loses its balance without it.
pub fn deletable(g: &SupportGraph, target: usize) -> bool {
    g.dependents(target)
        .into_iter()
        .all(|b| g.balanced_without(b, target))
}

/// The thesis' SEA deletion label (§5.2.2; Table 5.2's geometry-based column; Kartmann et al.
/// after Mojtahedzadeh et al.): `target` is safe to remove only when nothing rests on it. Unlike
/// [`deletable`] it asks no balance question: a block carrying anything is unsafe, however well
/// the rest is supported.
pub fn sea_deletable(g: &SupportGraph, target: usize) -> bool {
    g.dependents(target).is_empty()
}

/// Geometry-based directional label: nothing rests on `target`, and nothing stands in the path
/// it sweeps over [`PULL_DISTANCE_M`] along `direction` (bounds shrunk by the contact gap, so the
/// blocks it rests on and its side neighbours in contact are not in the way).
pub fn direction_safe(g: &SupportGraph, target: usize, direction: Direction) -> bool {
    if !g.dependents(target).is_empty() {
        return false;
    }
    let u = direction.unit();
    let (lo, hi) = g.bounds[target];
    let mut swept_lo = [0.0; 3];
    let mut swept_hi = [0.0; 3];
    for k in 0..3 {
        let shift = u[k] * PULL_DISTANCE_M;
        swept_lo[k] = lo[k].min(lo[k] + shift) + CONTACT_GAP_M;
        swept_hi[k] = hi[k].max(hi[k] + shift) - CONTACT_GAP_M;
    }
    (0..g.bounds.len()).filter(|&j| j != target).all(|j| {
        let (a, b) = g.bounds[j];
        (0..3).any(|k| b[k] <= swept_lo[k] || a[k] >= swept_hi[k])
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use farm_schemas::JENGA_BLOCK_SIZE;

    const L: f64 = JENGA_BLOCK_SIZE[0];
    const W: f64 = JENGA_BLOCK_SIZE[1];
    const H: f64 = JENGA_BLOCK_SIZE[2];

    /// Block `slot` (0, 1, 2) of Jenga layer `layer`: even layers along x, odd along y.
    fn jenga(layer: usize, slot: usize) -> Block {
        let off = (slot as f64 - 1.0) * W;
        let z = (layer as f64 + 0.5) * H;
        let (position, quaternion) = if layer.is_multiple_of(2) {
            ([0.0, off, z], [1.0, 0.0, 0.0, 0.0])
        } else {
            let s = std::f64::consts::FRAC_1_SQRT_2;
            ([off, 0.0, z], [s, 0.0, 0.0, s]) // 90° about z
        };
        Block {
            size: JENGA_BLOCK_SIZE,
            position,
            quaternion,
            mass: None,
            friction: None,
        }
    }

    fn tower(layers: &[&[usize]]) -> Vec<Block> {
        layers
            .iter()
            .enumerate()
            .flat_map(|(k, slots)| slots.iter().map(move |&s| jenga(k, s)))
            .collect()
    }

    #[test]
    fn in_full_layers_every_block_is_deletable() {
        let full: &[usize] = &[0, 1, 2];
        let blocks = tower(&[full; 6]);
        let g = SupportGraph::new(&blocks);
        for t in 0..blocks.len() {
            assert!(deletable(&g, t), "block {t}");
        }
        // Each block of layers 1..5 rests on the three of the layer below, the bottom on the table.
        assert_eq!(g.dependents(4), vec![6, 7, 8]);
        assert!(g.table[0].is_some() && g.table[3].is_none());
    }

    #[test]
    fn a_layer_reduced_to_one_edge_block_makes_its_one_supporter_not_deletable() {
        // Layer 1 keeps only its middle block; layer 2 only one edge block, resting on it alone.
        let blocks = tower(&[&[0, 1, 2], &[1], &[2]]);
        let g = SupportGraph::new(&blocks);
        let (middle, edge) = (3, 4);
        assert_eq!(g.dependents(middle), vec![edge]);
        assert!(!deletable(&g, middle), "the edge block's only support");
        assert!(deletable(&g, edge), "the top block");
        // Layer 1's block crosses all three bottom blocks: any one of them can go.
        assert_eq!(g.dependents(0), vec![middle]);
        assert!((0..3).all(|t| deletable(&g, t)));
    }

    #[test]
    fn sea_calls_a_block_unsafe_whenever_anything_rests_on_it() {
        // Six full layers: the balance rule lets any block go, SEA only the top layer's.
        let full: &[usize] = &[0, 1, 2];
        let blocks = tower(&[full; 6]);
        let g = SupportGraph::new(&blocks);
        for t in 0..blocks.len() {
            assert_eq!(sea_deletable(&g, t), t >= 15, "block {t}");
            assert!(deletable(&g, t), "block {t}");
        }
        // A block under a lone edge block: unsafe by both rules; the top block safe by both.
        let blocks = tower(&[&[0, 1, 2], &[1], &[2]]);
        let g = SupportGraph::new(&blocks);
        assert!(!sea_deletable(&g, 3) && !deletable(&g, 3));
        assert!(sea_deletable(&g, 4) && deletable(&g, 4));
        // A single block on the table, and a block beside (not under) another: nothing rests on
        // either.
        let g = SupportGraph::new(&[jenga(0, 0), jenga(0, 2)]);
        assert!(sea_deletable(&g, 0) && sea_deletable(&g, 1));
    }

    #[test]
    fn the_top_block_is_always_deletable_and_liftable() {
        for top in [&[0usize, 1, 2][..], &[0], &[2], &[0, 2]] {
            let blocks = tower(&[&[0, 1, 2], &[0, 1, 2], top]);
            let g = SupportGraph::new(&blocks);
            for t in 6..blocks.len() {
                assert!(deletable(&g, t), "top layer {top:?}, block {t}");
                assert!(
                    direction_safe(&g, t, Direction::Up),
                    "top layer {top:?}, block {t}"
                );
            }
        }
    }

    #[test]
    fn directions_need_nothing_on_top_and_a_free_path() {
        // Two layers: the top layer's middle block along its axis is free, sideways it is not.
        let blocks = tower(&[&[0, 1, 2], &[0, 1, 2]]);
        let g = SupportGraph::new(&blocks);
        let middle_top = 4; // along y
        assert!(direction_safe(&g, middle_top, Direction::Fw));
        assert!(direction_safe(&g, middle_top, Direction::Bk));
        assert!(
            !direction_safe(&g, middle_top, Direction::Lf),
            "its neighbour is in the way"
        );
        assert!(!direction_safe(&g, middle_top, Direction::Rt));
        // An edge block of the top layer can leave outwards, not across its neighbours.
        assert!(direction_safe(&g, 5, Direction::Rt));
        assert!(!direction_safe(&g, 5, Direction::Lf));
        // Anything under load is unsafe in every direction.
        for d in Direction::ALL {
            assert!(!direction_safe(&g, 1, d), "{d:?}");
        }
    }

    #[test]
    fn a_block_is_balanced_while_its_centre_is_over_its_support() {
        let stack = |shift: f64| {
            let mut top = jenga(0, 1);
            top.position = [shift, 0.0, 1.5 * H];
            SupportGraph::new(&[jenga(0, 1), top])
        };
        for (shift, balanced) in [
            (0.0, true),
            (0.3 * L, true),
            (0.45 * L, true),
            (0.6 * L, false),
        ] {
            let g = stack(shift);
            assert_eq!(g.dependents(0), vec![1], "shift {shift}");
            assert_eq!(g.balanced_without(1, usize::MAX), balanced, "shift {shift}");
            assert!(!deletable(&g, 0), "the top rests on nothing else");
        }
        // Lifted 1 cm off it, the top block is no longer supported by it.
        let mut g = vec![jenga(0, 1), jenga(0, 1)];
        g[1].position[2] = 1.5 * H + 0.01;
        assert!(SupportGraph::new(&g).dependents(0).is_empty());
    }
}
