//! Contact sheets: one PNG per scenario, a row per view, columns RGB | depth | segmentation |
//! target mask | effect mask — so a person can look at what the farm makes; and the two masks
//! as the shards define them.

use std::io::Write;

use farm_dataset::ShardSample;

/// The target mask of a view's segmentation: 255 where block `target` is.
pub fn target_mask(segmentation: &[u8], target: u32) -> Vec<u8> {
    segmentation
        .iter()
        .map(|&s| if u32::from(s) == target + 1 { 255 } else { 0 })
        .collect()
}

/// The effect mask of a view's segmentation: 255 where any block of `effect` is.
pub fn effect_mask(segmentation: &[u8], effect: &[u32]) -> Vec<u8> {
    segmentation
        .iter()
        .map(|&s| {
            if s > 0 && effect.contains(&(u32::from(s) - 1)) {
                255
            } else {
                0
            }
        })
        .collect()
}

/// One view's images as the sheet needs them.
#[derive(Debug, Clone, Copy)]
pub struct SheetView<'a> {
    /// rgb8, row-major from the top.
    pub rgb: &'a [u8],
    /// Metres.
    pub depth: &'a [f32],
    /// 0 = background, k + 1 = block k.
    pub segmentation: &'a [u8],
}

/// Gap between panels (px).
const GAP: usize = 2;

/// Colour of instance id `k` in the segmentation panel (0 = background: black).
fn palette(k: u8) -> [u8; 3] {
    if k == 0 {
        return [0, 0, 0];
    }
    let h = (f64::from(k) * 0.618_034) % 1.0;
    let i = (h * 6.0) as u32;
    let f = h * 6.0 - f64::from(i);
    let (q, t) = ((255.0 * (1.0 - f)) as u8, (255.0 * f) as u8);
    match i % 6 {
        0 => [255, t, 0],
        1 => [q, 255, 0],
        2 => [0, 255, t],
        3 => [0, q, 255],
        4 => [t, 0, 255],
        _ => [255, 0, q],
    }
}

/// The sheet as RGB8 pixels and its size.
pub fn compose(
    views: &[SheetView<'_>],
    target: u32,
    effect: &[u32],
    width: usize,
    height: usize,
) -> (Vec<u8>, usize, usize) {
    let cols = 5;
    let sw = cols * width + (cols - 1) * GAP;
    let sh = views.len() * height + views.len().saturating_sub(1) * GAP;
    let mut out = vec![255u8; sw * sh * 3];
    for (v, view) in views.iter().enumerate() {
        let (lo, hi) = view
            .depth
            .iter()
            .filter(|d| d.is_finite())
            .fold((f32::INFINITY, f32::NEG_INFINITY), |(a, b), &d| {
                (a.min(d), b.max(d))
            });
        let tmask = target_mask(view.segmentation, target);
        let emask = effect_mask(view.segmentation, effect);
        for y in 0..height {
            for x in 0..width {
                let i = y * width + x;
                let d = view.depth[i];
                let g = if hi > lo {
                    (255.0 * (hi - d) / (hi - lo)).clamp(0.0, 255.0) as u8
                } else {
                    0
                };
                let rgb = &view.rgb[3 * i..3 * i + 3];
                let panels: [[u8; 3]; 5] = [
                    [rgb[0], rgb[1], rgb[2]],
                    [g, g, g],
                    palette(view.segmentation[i]),
                    [tmask[i]; 3],
                    [emask[i]; 3],
                ];
                for (c, p) in panels.iter().enumerate() {
                    let px = c * (width + GAP) + x;
                    let py = v * (height + GAP) + y;
                    out[3 * (py * sw + px)..3 * (py * sw + px) + 3].copy_from_slice(p);
                }
            }
        }
    }
    (out, sw, sh)
}

/// Encodes RGB8 pixels as PNG.
pub fn write_png(w: impl Write, rgb: &[u8], width: usize, height: usize) -> std::io::Result<()> {
    let mut enc = png::Encoder::new(w, width as u32, height as u32);
    enc.set_color(png::ColorType::Rgb);
    enc.set_depth(png::BitDepth::Eight);
    let mut writer = enc.write_header().map_err(std::io::Error::other)?;
    writer
        .write_image_data(rgb)
        .map_err(std::io::Error::other)?;
    writer.finish().map_err(std::io::Error::other)
}

/// Writes an RGB image as a PNG file at `path`, atomically ([`farm_dataset::AtomicFile`]).
pub fn save_png(
    path: &std::path::Path,
    rgb: &[u8],
    width: usize,
    height: usize,
) -> std::io::Result<()> {
    let mut f = farm_dataset::AtomicFile::create(path)?;
    write_png(&mut f, rgb, width, height)?;
    f.commit().map(|_| ())
}

/// A shard sample's contact sheet as PNG bytes (what `farm export-png` writes for it).
pub fn sample_png(s: &ShardSample) -> std::io::Result<Vec<u8>> {
    let views: Vec<SheetView<'_>> = s
        .views
        .iter()
        .map(|v| SheetView {
            rgb: &v.rgb,
            depth: &v.depth,
            segmentation: &v.segmentation,
        })
        .collect();
    let (w, h) = s
        .views
        .first()
        .map_or((0, 0), |v| (v.width as usize, v.height as usize));
    // The reader checks each view against its own camera; a sheet needs them all alike.
    if s.views
        .iter()
        .any(|v| (v.width as usize, v.height as usize) != (w, h))
    {
        return Err(std::io::Error::new(
            std::io::ErrorKind::InvalidData,
            "views of different sizes cannot share a contact sheet",
        ));
    }
    let (px, sw, sh) = compose(&views, s.label.target, &s.label.agnostic.effect, w, h);
    let mut out = Vec::new();
    write_png(&mut out, &px, sw, sh)?;
    Ok(out)
}
