//! Domain randomisation (thesis §4.1.2: table texture and block colours; plus lights): drawn per
//! (job seed, scene, target) so every view of a scenario shows the same world, recorded with the
//! scenario, and applied to the compiled model without recompiling it.

use serde::{Deserialize, Serialize};

use farm_schemas::SceneKey;

use super::mj::MjScene;
use super::mjcf::{FIRST_BLOCK_GEOM, LIGHTS, TEXTURE_SIZE};
use farm_schemas::rng::{Purpose, Stream};

/// Procedural table texture families.
// The serialised names (render sidecar JSON) are spelled out like `as_str`'s, so renaming a
// variant changes no output.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum TableTexture {
    /// One colour.
    #[serde(rename = "solid")]
    Solid,
    /// Two-colour checkerboard.
    #[serde(rename = "checker")]
    Checker,
    /// Wood-like rings with noise.
    #[serde(rename = "wood")]
    Wood,
}

impl TableTexture {
    /// The name shards record (`ScenarioRecord.table_texture`): part of the data contract, so
    /// it is spelled out here and never derived from the variant's Rust name.
    pub fn as_str(self) -> &'static str {
        match self {
            TableTexture::Solid => "solid",
            TableTexture::Checker => "checker",
            TableTexture::Wood => "wood",
        }
    }
}

/// One light's parameters.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct LightParams {
    /// Position (m).
    pub position: [f64; 3],
    /// Diffuse intensity (0..1, grey).
    pub intensity: f64,
}

/// Everything randomised for one scenario.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Randomization {
    /// RGBA of each block, in block order.
    pub block_rgba: Vec<[f32; 4]>,
    /// Table texture family.
    pub table_texture: TableTexture,
    /// The texture's two colours (RGB, 0..1).
    pub table_colors: [[f32; 3]; 2],
    /// Checker / ring period in texels.
    pub table_period: u32,
    /// Active lights (1..=3).
    pub lights: Vec<LightParams>,
}

fn hsv(h: f64, s: f64, v: f64) -> [f32; 3] {
    let i = (h * 6.0).floor();
    let f = h * 6.0 - i;
    let (p, q, t) = (v * (1.0 - s), v * (1.0 - f * s), v * (1.0 - (1.0 - f) * s));
    let (r, g, b) = match i as i64 % 6 {
        0 => (v, t, p),
        1 => (q, v, p),
        2 => (p, v, t),
        3 => (p, q, v),
        4 => (t, p, v),
        _ => (v, p, q),
    };
    [r as f32, g as f32, b as f32]
}

impl Randomization {
    /// Draws the randomisation of scenario `target` of a scene.
    pub fn draw(seed: u64, key: SceneKey, target: u32, blocks: usize) -> Self {
        let mut s = Stream::for_scene_with(seed, key, Purpose::Render as u64, &[u64::from(target)]);
        let block_rgba = (0..blocks)
            .map(|_| {
                let [r, g, b] = hsv(s.uniform(), s.range(0.45, 1.0), s.range(0.45, 1.0));
                [r, g, b, 1.0]
            })
            .collect();
        let table_texture = match s.below(3) {
            0 => TableTexture::Solid,
            1 => TableTexture::Checker,
            _ => TableTexture::Wood,
        };
        let c0 = hsv(s.uniform(), s.range(0.0, 0.6), s.range(0.25, 0.9));
        let c1 = hsv(s.uniform(), s.range(0.0, 0.6), s.range(0.25, 0.9));
        let table_period = 8 + s.below(40) as u32;
        let n = 1 + s.below(LIGHTS as u64) as usize;
        let lights = (0..n)
            .map(|_| {
                let az = s.range(0.0, std::f64::consts::TAU);
                let el = s.range(35f64.to_radians(), 85f64.to_radians());
                let r = s.range(0.8, 1.6);
                LightParams {
                    position: [
                        r * el.cos() * az.cos(),
                        r * el.cos() * az.sin(),
                        r * el.sin(),
                    ],
                    intensity: s.range(0.3, 0.8),
                }
            })
            .collect();
        Randomization {
            block_rgba,
            table_texture,
            table_colors: [c0, c1],
            table_period,
            lights,
        }
    }

    /// The table texture as RGB texels.
    pub fn texture(&self) -> Vec<u8> {
        let n = TEXTURE_SIZE;
        let p = self.table_period.max(1) as usize;
        let [a, b] = self.table_colors;
        let mut out = Vec::with_capacity(n * n * 3);
        let mut noise = Stream::from_words(&[u64::from(self.table_period), a[0].to_bits().into()]);
        for y in 0..n {
            for x in 0..n {
                let t = match self.table_texture {
                    TableTexture::Solid => 0.0,
                    TableTexture::Checker => f32::from(((x / p) + (y / p)) % 2 == 1),
                    TableTexture::Wood => {
                        // Rings around an off-texture centre, wobbled by noise.
                        let (dx, dy) = (x as f32 - n as f32 * 1.7, y as f32 * 0.15);
                        let r = (dx * dx + dy * dy).sqrt() / p as f32;
                        let ring = 0.5 + 0.5 * (r * std::f32::consts::TAU).sin();
                        (ring * 0.8 + 0.2 * noise.uniform() as f32).clamp(0.0, 1.0)
                    }
                };
                for ch in 0..3 {
                    out.push(((a[ch] * (1.0 - t) + b[ch] * t) * 255.0).round() as u8);
                }
            }
        }
        out
    }

    /// Writes colours, texture and lights into the compiled model. The model was built by
    /// `mjcf::build` (geom 0 the table, `FIRST_BLOCK_GEOM..` the blocks, one RGB texture of
    /// `TEXTURE_SIZE`², `LIGHTS` lights); anything it lacks is skipped rather than written.
    pub(crate) fn apply(&self, mj: &mut MjScene) {
        let texture = self.texture();
        let m = mj.model_mut();
        let ngeom = m.ngeom();
        for (k, &rgba) in self.block_rgba.iter().enumerate() {
            let g = FIRST_BLOCK_GEOM + k;
            if g < ngeom {
                m.set_geom_rgba(g, rgba);
            }
        }
        // A texture of another shape is left as compiled (the setter checks and says false).
        let _ = m.set_texture_rgb(0, &texture);
        for l in 0..m.nlight().min(LIGHTS) {
            m.set_light_active(l, l < self.lights.len());
            if let Some(p) = self.lights.get(l) {
                let n =
                    (p.position[0].powi(2) + p.position[1].powi(2) + p.position[2].powi(2)).sqrt();
                // Point at the table centre.
                let dir = p.position.map(|x| -x / n);
                m.set_light(l, p.position, dir, [p.intensity as f32; 3]);
            }
        }
        mj.upload_texture(0);
        mj.forward();
    }
}
