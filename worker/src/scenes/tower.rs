//! Tower scenes: 1–4 blocks stacked, each on a random face with a random yaw and a small offset,
//! at a uniformly sampled base location. The sanity set: only the top block is removable.

use farm_schemas::{Block, SceneKey, JENGA_BLOCK_SIZE};

use super::{quat_mul, yaw_quaternion, SCENE_AREA_HALF_M};
use farm_schemas::rng::{Purpose, Stream};

/// Largest xy offset of a block relative to the one below (m): "small offsets".
const MAX_OFFSET_M: f64 = 0.005;
/// The combined centre of mass above a block must stay this far inside its top face (m),
/// so generated towers stand without relying on the solver's tolerance.
const SUPPORT_MARGIN_M: f64 = 0.002;
/// Offset draws before falling back to a perfectly aligned tower.
const MAX_ATTEMPTS: usize = 32;

/// Rotations that put each local axis vertical: x (standing on end), y (on its side), z (flat).
fn resting_face(axis: u64) -> ([f64; 4], f64) {
    let s = std::f64::consts::FRAC_1_SQRT_2;
    match axis {
        // −90° about y maps local x onto world z.
        0 => ([s, 0.0, -s, 0.0], JENGA_BLOCK_SIZE[0]),
        // +90° about x maps local y onto world z.
        1 => ([s, s, 0.0, 0.0], JENGA_BLOCK_SIZE[1]),
        _ => ([1.0, 0.0, 0.0, 0.0], JENGA_BLOCK_SIZE[2]),
    }
}

/// Horizontal half extents of a block resting on `axis`, in its own yawed frame.
fn footprint(axis: u64) -> (f64, f64) {
    let [l, w, h] = JENGA_BLOCK_SIZE;
    match axis {
        0 => (h / 2.0, w / 2.0),
        1 => (l / 2.0, h / 2.0),
        _ => (l / 2.0, w / 2.0),
    }
}

/// Generates a tower of `key.param` blocks.
pub fn generate(seed: u64, key: SceneKey) -> Vec<Block> {
    let n = key.param.max(1) as usize;
    let mut rng = Stream::for_scene(seed, key, Purpose::Layout);
    let base = [
        rng.range(-SCENE_AREA_HALF_M * 0.75, SCENE_AREA_HALF_M * 0.75),
        rng.range(-SCENE_AREA_HALF_M * 0.75, SCENE_AREA_HALF_M * 0.75),
    ];
    let axes: Vec<u64> = (0..n).map(|_| rng.below(3)).collect();
    let yaws: Vec<f64> = (0..n)
        .map(|_| rng.range(0.0, std::f64::consts::TAU))
        .collect();

    let mut xy = vec![base; n];
    let mut ok = false;
    for _ in 0..MAX_ATTEMPTS {
        for k in 1..n {
            xy[k] = [
                xy[k - 1][0] + rng.range(-MAX_OFFSET_M, MAX_OFFSET_M),
                xy[k - 1][1] + rng.range(-MAX_OFFSET_M, MAX_OFFSET_M),
            ];
        }
        if supported(&xy, &axes, &yaws) {
            ok = true;
            break;
        }
    }
    if !ok {
        xy = vec![base; n];
    }

    let mut z = 0.0;
    let mut blocks = Vec::with_capacity(n);
    for k in 0..n {
        let (rest, height) = resting_face(axes[k]);
        let q = quat_mul(yaw_quaternion(yaws[k]), rest);
        blocks.push(Block::new(
            JENGA_BLOCK_SIZE,
            [xy[k][0], xy[k][1], z + height / 2.0],
            q,
        ));
        z += height;
    }
    blocks
}

/// Every contact between consecutive blocks holds the centre of mass of everything above it,
/// with margin: the combined centre of blocks k.. must lie inside the top face of block k − 1 and
/// inside the bottom face of block k (the contact patch is their intersection; both convex).
fn supported(xy: &[[f64; 2]], axes: &[u64], yaws: &[f64]) -> bool {
    let inside = |c: [f64; 2], k: usize| {
        let (dx, dy) = (c[0] - xy[k][0], c[1] - xy[k][1]);
        let (cs, sn) = (yaws[k].cos(), yaws[k].sin());
        let (u, v) = (cs * dx + sn * dy, -sn * dx + cs * dy);
        let (hu, hv) = footprint(axes[k]);
        u.abs() <= hu - SUPPORT_MARGIN_M && v.abs() <= hv - SUPPORT_MARGIN_M
    };
    // Equal masses: the centre of mass of blocks k.. is the mean of their centres.
    (1..xy.len()).all(|k| {
        let m = (xy.len() - k) as f64;
        let c = [
            xy[k..].iter().map(|p| p[0]).sum::<f64>() / m,
            xy[k..].iter().map(|p| p[1]).sum::<f64>() / m,
        ];
        inside(c, k - 1) && inside(c, k)
    })
}
