//! Learning curves and bar charts as PNG, drawn here (panels, axes, min/max ticks, lines, bars, a
//! legend in a built-in 5×7 pixel font) so a run needs no font files or plotting stack on a bare node.

/// One line of a panel: a name, a colour and (x, y) points.
pub struct Series {
    name: String,
    rgb: [u8; 3],
    points: Vec<(f64, f64)>,
}

impl Series {
    /// A named, coloured line.
    pub fn new(name: &str, rgb: [u8; 3], points: Vec<(f64, f64)>) -> Self {
        Series {
            name: name.into(),
            rgb,
            points: points
                .into_iter()
                .filter(|(x, y)| x.is_finite() && y.is_finite())
                .collect(),
        }
    }
}

const PANEL_W: usize = 420;
const H: usize = 300;
const MARGIN_L: usize = 56;
const MARGIN_R: usize = 14;
const MARGIN_T: usize = 26;
const MARGIN_B: usize = 30;

struct Canvas {
    w: usize,
    px: Vec<u8>,
}

impl Canvas {
    fn set(&mut self, x: i64, y: i64, rgb: [u8; 3]) {
        if x >= 0 && y >= 0 && (x as usize) < self.w && (y as usize) < H {
            let i = 3 * (y as usize * self.w + x as usize);
            self.px[i..i + 3].copy_from_slice(&rgb);
        }
    }

    fn line(&mut self, (x0, y0): (f64, f64), (x1, y1): (f64, f64), rgb: [u8; 3], thick: bool) {
        let n = ((x1 - x0).abs().max((y1 - y0).abs()).ceil() as usize).max(1);
        for i in 0..=n {
            let t = i as f64 / n as f64;
            let (x, y) = (
                (x0 + t * (x1 - x0)).round() as i64,
                (y0 + t * (y1 - y0)).round() as i64,
            );
            self.set(x, y, rgb);
            if thick {
                self.set(x + 1, y, rgb);
                self.set(x, y + 1, rgb);
            }
        }
    }

    fn text(&mut self, x: usize, y: usize, s: &str, rgb: [u8; 3]) {
        for (k, c) in s.chars().enumerate() {
            let g = glyph(c);
            for (row, bits) in g.iter().enumerate() {
                for col in 0..5 {
                    if bits & (0b10000 >> col) != 0 {
                        self.set((x + 6 * k + col) as i64, (y + row) as i64, rgb);
                    }
                }
            }
        }
    }
}

/// Compact number for tick labels.
fn label(v: f64) -> String {
    if v != 0.0 && (v.abs() < 1e-3 || v.abs() >= 1e4) {
        format!("{v:.1E}")
    } else if v.abs() >= 100.0 {
        format!("{v:.0}")
    } else {
        format!("{v:.3}")
    }
}

/// Draws side-by-side panels, each a title and its series over x = epoch, as a PNG file's bytes.
pub fn plot_curves(panels: &[(&str, &[Series])]) -> std::io::Result<Vec<u8>> {
    let w = PANEL_W * panels.len().max(1);
    let mut c = Canvas {
        w,
        px: vec![255; 3 * w * H],
    };
    let grey = [90, 90, 90];
    for (p, (title, series)) in panels.iter().enumerate() {
        let ox = p * PANEL_W;
        let (l, r, t, b) = (
            ox + MARGIN_L,
            ox + PANEL_W - MARGIN_R,
            MARGIN_T,
            H - MARGIN_B,
        );
        let pts = series.iter().flat_map(|s| s.points.iter());
        let (mut x0, mut x1, mut y0, mut y1) = (f64::MAX, f64::MIN, f64::MAX, f64::MIN);
        for &(x, y) in pts {
            x0 = x0.min(x);
            x1 = x1.max(x);
            y0 = y0.min(y);
            y1 = y1.max(y);
        }
        if x0 > x1 {
            (x0, x1, y0, y1) = (0.0, 1.0, 0.0, 1.0);
        }
        if x1 - x0 < 1e-12 {
            x1 = x0 + 1.0;
        }
        if y1 - y0 < 1e-12 {
            (y0, y1) = (y0 - 0.5, y1 + 0.5);
        }
        let pad = 0.05 * (y1 - y0);
        let (y0, y1) = (y0 - pad, y1 + pad);
        let sx = |x: f64| l as f64 + (x - x0) / (x1 - x0) * (r - l) as f64;
        let sy = |y: f64| b as f64 - (y - y0) / (y1 - y0) * (b - t) as f64;
        c.line((l as f64, t as f64), (l as f64, b as f64), grey, false);
        c.line((l as f64, b as f64), (r as f64, b as f64), grey, false);
        c.text(l, 8, title, [0, 0, 0]);
        c.text(ox + 4, t, &label(y1), grey);
        c.text(ox + 4, b - 7, &label(y0), grey);
        c.text(l, b + 6, &label(x0), grey);
        let last = label(x1);
        c.text(r.saturating_sub(6 * last.len()), b + 6, &last, grey);
        c.text((l + r) / 2 - 15, b + 16, "EPOCH", grey);
        for (k, s) in series.iter().enumerate() {
            for pair in s.points.windows(2) {
                c.line(
                    (sx(pair[0].0), sy(pair[0].1)),
                    (sx(pair[1].0), sy(pair[1].1)),
                    s.rgb,
                    true,
                );
            }
            if let [(x, y)] = s.points[..] {
                c.line((sx(x) - 2.0, sy(y)), (sx(x) + 2.0, sy(y)), s.rgb, true);
            }
            let ly = t + 4 + 11 * k;
            c.line(
                (r as f64 - 150.0, ly as f64 + 3.0),
                (r as f64 - 136.0, ly as f64 + 3.0),
                s.rgb,
                true,
            );
            c.text(r - 130, ly, &s.name, [0, 0, 0]);
        }
    }
    encode_png(w, &c.px)
}

/// One group of bars: a name, a colour and a value per category (NaN leaves a gap).
pub struct Bars {
    name: String,
    rgb: [u8; 3],
    values: Vec<f64>,
}

impl Bars {
    /// A named, coloured group.
    pub fn new(name: &str, rgb: [u8; 3], values: Vec<f64>) -> Self {
        Bars {
            name: name.into(),
            rgb,
            values,
        }
    }
}

/// Draws grouped bars, one cluster per category (at most [`MAX_CATEGORIES`] drawn), from 0 to
/// `y_max` (the largest value when `None`), as a PNG file's bytes.
pub fn plot_bars(
    title: &str,
    categories: &[String],
    groups: &[Bars],
    y_max: Option<f64>,
) -> std::io::Result<Vec<u8>> {
    let n = categories.len().clamp(1, MAX_CATEGORIES);
    let slot = 12 * groups.len().max(1) + 14;
    let w = (MARGIN_L + MARGIN_R + n * slot).max(PANEL_W);
    let mut c = Canvas {
        w,
        px: vec![255; 3 * w * H],
    };
    let grey = [90, 90, 90];
    let (l, r, t, b) = (
        MARGIN_L,
        w - MARGIN_R,
        MARGIN_T + 11 * groups.len(),
        H - MARGIN_B,
    );
    let top = y_max
        .filter(|m| m.is_finite() && *m > 0.0)
        .unwrap_or_else(|| {
            groups
                .iter()
                .flat_map(|g| g.values.iter().copied())
                .filter(|v| v.is_finite())
                .fold(0.0, f64::max)
        })
        .max(1e-12);
    let sy = |y: f64| b as f64 - (y.clamp(0.0, top) / top) * (b - t) as f64;
    c.line((l as f64, t as f64), (l as f64, b as f64), grey, false);
    c.line((l as f64, b as f64), (r as f64, b as f64), grey, false);
    c.text(l, 8, title, [0, 0, 0]);
    c.text(4, t, &label(top), grey);
    c.text(4, b - 7, "0", grey);
    for (k, g) in groups.iter().enumerate() {
        let ly = MARGIN_T + 11 * k;
        for dy in 0..7 {
            c.line(
                (r as f64 - 150.0, (ly + dy) as f64),
                (r as f64 - 143.0, (ly + dy) as f64),
                g.rgb,
                false,
            );
        }
        c.text(r - 138, ly, &g.name, [0, 0, 0]);
    }
    for (i, cat) in categories.iter().take(n).enumerate() {
        let x0 = l + 8 + i * slot;
        for (k, g) in groups.iter().enumerate() {
            let Some(&v) = g.values.get(i).filter(|v| v.is_finite()) else {
                continue;
            };
            let bx = x0 + 12 * k;
            let y = sy(v);
            for dx in 0..10 {
                c.line(
                    ((bx + dx) as f64, y),
                    ((bx + dx) as f64, b as f64),
                    g.rgb,
                    false,
                );
            }
        }
        let short: String = cat.chars().take(slot / 6).collect();
        c.text(x0, b + 6, &short, grey);
    }
    encode_png(w, &c.px)
}

/// Most categories one bar chart draws: wider charts stop being readable.
pub const MAX_CATEGORIES: usize = 40;

/// A failed encode is an error: an empty `curves.png` would look like a run with no curves.
fn encode_png(w: usize, rgb: &[u8]) -> std::io::Result<Vec<u8>> {
    let mut out = Vec::new();
    {
        let mut enc = png::Encoder::new(&mut out, w as u32, H as u32);
        enc.set_color(png::ColorType::Rgb);
        enc.set_depth(png::BitDepth::Eight);
        let mut wr = enc.write_header().map_err(std::io::Error::other)?;
        wr.write_image_data(rgb).map_err(std::io::Error::other)?;
        wr.finish().map_err(std::io::Error::other)?;
    }
    Ok(out)
}

/// 5×7 glyphs, one byte per row, high bit = left column.
fn glyph(c: char) -> [u8; 7] {
    match c.to_ascii_uppercase() {
        '0' => [14, 17, 19, 21, 25, 17, 14],
        '1' => [4, 12, 4, 4, 4, 4, 14],
        '2' => [14, 17, 1, 2, 4, 8, 31],
        '3' => [31, 2, 4, 2, 1, 17, 14],
        '4' => [2, 6, 10, 18, 31, 2, 2],
        '5' => [31, 16, 30, 1, 1, 17, 14],
        '6' => [6, 8, 16, 30, 17, 17, 14],
        '7' => [31, 1, 2, 4, 8, 8, 8],
        '8' => [14, 17, 17, 14, 17, 17, 14],
        '9' => [14, 17, 17, 15, 1, 2, 12],
        '.' => [0, 0, 0, 0, 0, 12, 12],
        '-' => [0, 0, 0, 31, 0, 0, 0],
        '+' => [0, 4, 4, 31, 4, 4, 0],
        'A' => [14, 17, 17, 31, 17, 17, 17],
        'B' => [30, 17, 17, 30, 17, 17, 30],
        'C' => [14, 17, 16, 16, 16, 17, 14],
        'D' => [28, 18, 17, 17, 17, 18, 28],
        'E' => [31, 16, 16, 30, 16, 16, 31],
        'F' => [31, 16, 16, 30, 16, 16, 16],
        'G' => [14, 17, 16, 23, 17, 17, 15],
        'H' => [17, 17, 17, 31, 17, 17, 17],
        'I' => [14, 4, 4, 4, 4, 4, 14],
        'L' => [16, 16, 16, 16, 16, 16, 31],
        'M' => [17, 27, 21, 21, 17, 17, 17],
        'N' => [17, 17, 25, 21, 19, 17, 17],
        'O' => [14, 17, 17, 17, 17, 17, 14],
        'P' => [30, 17, 17, 30, 16, 16, 16],
        'R' => [30, 17, 17, 30, 20, 18, 17],
        'S' => [15, 16, 16, 14, 1, 1, 30],
        'T' => [31, 4, 4, 4, 4, 4, 4],
        'U' => [17, 17, 17, 17, 17, 17, 14],
        'V' => [17, 17, 17, 17, 17, 10, 4],
        'W' => [17, 17, 17, 21, 21, 21, 10],
        'Y' => [17, 17, 10, 4, 4, 4, 4],
        'J' => [7, 2, 2, 2, 2, 18, 12],
        'K' => [17, 18, 20, 24, 20, 18, 17],
        'Q' => [14, 17, 17, 17, 21, 18, 13],
        'X' => [17, 17, 10, 4, 10, 17, 17],
        'Z' => [31, 1, 2, 4, 8, 16, 31],
        '_' => [0, 0, 0, 0, 0, 0, 31],
        '%' => [24, 25, 2, 4, 8, 19, 3],
        '/' => [0, 1, 2, 4, 8, 16, 0],
        _ => [0; 7],
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_plot_is_a_png_of_the_expected_size_with_the_lines_drawn() {
        let s = [Series::new(
            "TRAIN LOSS",
            [200, 0, 0],
            vec![(1.0, 0.7), (2.0, 0.5), (3.0, 0.2)],
        )];
        let bytes = plot_curves(&[("LOSS", &s[..]), ("F1", &s[..])]).unwrap();
        let dec = png::Decoder::new(std::io::Cursor::new(bytes));
        let mut r = dec.read_info().expect("a PNG");
        let mut buf = vec![0; r.output_buffer_size()];
        let info = r.next_frame(&mut buf).expect("one frame");
        assert_eq!((info.width, info.height), (2 * PANEL_W as u32, H as u32));
        let red = buf.chunks_exact(3).filter(|p| p == &[200, 0, 0]).count();
        assert!(red > 200, "the line and legend are drawn: {red} px");
    }
}
