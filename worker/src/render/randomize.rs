//! Domain randomisation (thesis §4.1.2: table texture and block colours; plus lights): drawn per
//! (job seed, scene, target) so every view of a scenario shows the same world, recorded with the
//! scenario, and applied to the compiled model without recompiling it.

use serde::{Deserialize, Serialize};

use farm_schemas::SceneKey;

use super::mj::MjScene;
use super::mjcf::{FIRST_BLOCK_GEOM, LIGHTS, TEXTURE_SIZE};
use crate::rng::{Purpose, Stream};

/// Procedural table texture families.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum TableTexture {
    /// One colour.
    Solid,
    /// Two-colour checkerboard.
    Checker,
    /// Wood-like rings with noise.
    Wood,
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

    /// Writes colours, texture and lights into the compiled model.
    pub(crate) fn apply(&self, mj: &mut MjScene) {
        let texture = self.texture();
        // SAFETY: the model was built by mjcf::build: geom 0 the table, FIRST_BLOCK_GEOM.. the
        // blocks (block_rgba has one entry per block), one RGB texture of TEXTURE_SIZE², and
        // LIGHTS lights. Writes stay inside those arrays.
        unsafe {
            let m = &mut *mj.model;
            let ngeom = m.ngeom as usize;
            for (k, rgba) in self.block_rgba.iter().enumerate() {
                let g = FIRST_BLOCK_GEOM + k;
                if g < ngeom {
                    std::ptr::copy_nonoverlapping(rgba.as_ptr(), m.geom_rgba.add(4 * g), 4);
                }
            }
            if m.ntex > 0
                && *m.tex_nchannel == 3
                && texture.len() == (*m.tex_width * *m.tex_height * 3) as usize
            {
                let adr = *m.tex_adr as usize;
                std::ptr::copy_nonoverlapping(texture.as_ptr(), m.tex_data.add(adr), texture.len());
            }
            for l in 0..(m.nlight as usize).min(LIGHTS) {
                let active = l < self.lights.len();
                *m.light_active.add(l) = active;
                if let Some(p) = self.lights.get(l) {
                    for i in 0..3 {
                        *m.light_pos.add(3 * l + i) = p.position[i];
                        // Point at the table centre.
                        let n =
                            (p.position[0].powi(2) + p.position[1].powi(2) + p.position[2].powi(2))
                                .sqrt();
                        *m.light_dir.add(3 * l + i) = -p.position[i] / n;
                        *m.light_diffuse.add(3 * l + i) = p.intensity as f32;
                    }
                }
            }
        }
        mj.upload_texture(0);
        mj.forward();
    }
}
