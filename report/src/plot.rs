//! Learning curves and bar charts as PNG, drawn with `plotters` (its bitmap backend) in DejaVu
//! Sans, a font compiled into the binary, so a run needs no font files or system plotting stack
//! on a bare node.

use std::sync::OnceLock;

use plotters::coord::types::RangedCoordf64;
use plotters::coord::Shift;
use plotters::prelude::*;
use plotters::style::{register_font, FontStyle};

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

/// Most categories one bar chart draws: wider charts stop being readable.
pub const MAX_CATEGORIES: usize = 40;

const PANEL_W: u32 = 480;
const H: u32 = 320;
/// The light grid lines and the legend's frame.
const GRID: RGBColor = RGBColor(240, 240, 240);
const LEGEND_BORDER: RGBColor = RGBColor(180, 180, 180);
/// The family every text of a plot is drawn in (registered once, from the embedded font).
const FONT: &str = "sans-serif";

fn err(e: impl std::fmt::Display) -> std::io::Error {
    std::io::Error::other(format!("plot: {e}"))
}

/// Registers DejaVu Sans under [`FONT`] the first time a plot is drawn.
fn font() -> std::io::Result<()> {
    static REGISTERED: OnceLock<bool> = OnceLock::new();
    let ok = *REGISTERED
        .get_or_init(|| register_font(FONT, FontStyle::Normal, dejavu::sans::regular()).is_ok());
    if ok {
        Ok(())
    } else {
        Err(err("the embedded DejaVu Sans font did not load"))
    }
}

fn colour(rgb: [u8; 3]) -> RGBColor {
    RGBColor(rgb[0], rgb[1], rgb[2])
}

/// Compact number for tick labels: no trailing zeros, so an epoch axis reads 1, 2, 3.
fn label(v: f64) -> String {
    if v != 0.0 && (v.abs() < 1e-3 || v.abs() >= 1e4) {
        format!("{v:.1e}")
    } else if v.abs() >= 100.0 {
        format!("{v:.0}")
    } else {
        let s = format!("{v:.3}");
        s.trim_end_matches('0').trim_end_matches('.').to_string()
    }
}

/// The x and y ranges that hold every point, padded; a unit square when there are none.
fn bounds(series: &[Series]) -> (std::ops::Range<f64>, std::ops::Range<f64>) {
    let (mut x0, mut x1, mut y0, mut y1) = (f64::MAX, f64::MIN, f64::MAX, f64::MIN);
    for &(x, y) in series.iter().flat_map(|s| s.points.iter()) {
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
    (x0..x1, y0 - pad..y1 + pad)
}

/// Both kinds of chart: f64 on both axes, in a bitmap.
type Chart<'a, 'b> =
    ChartContext<'a, BitMapBackend<'b>, Cartesian2d<RangedCoordf64, RangedCoordf64>>;

/// The series' names, top right, over a light box.
fn legend<'a, 'b>(chart: &mut Chart<'a, 'b>) -> std::io::Result<()>
where
    'b: 'a,
{
    chart
        .configure_series_labels()
        .label_font((FONT, 12))
        .background_style(WHITE.mix(0.85))
        .border_style(LEGEND_BORDER)
        .position(SeriesLabelPosition::UpperRight)
        .draw()
        .map_err(err)
}

fn curves_panel(
    area: &DrawingArea<BitMapBackend<'_>, Shift>,
    title: &str,
    series: &[Series],
) -> std::io::Result<()> {
    let (xr, yr) = bounds(series);
    let mut chart = ChartBuilder::on(area)
        .caption(title, (FONT, 17))
        .margin(10)
        .margin_right(24)
        .x_label_area_size(36)
        .y_label_area_size(56)
        .build_cartesian_2d(xr, yr)
        .map_err(err)?;
    chart
        .configure_mesh()
        .x_desc("epoch")
        .x_labels(6)
        .y_labels(6)
        .x_label_formatter(&|v| label(*v))
        .y_label_formatter(&|v| label(*v))
        .label_style((FONT, 12))
        .max_light_lines(1)
        .light_line_style(GRID)
        .draw()
        .map_err(err)?;
    for s in series {
        let c = colour(s.rgb);
        let style = c.stroke_width(2);
        let drawn = if let [p] = s.points[..] {
            chart.draw_series(std::iter::once(Circle::new(p, 3, c.filled())))
        } else {
            chart.draw_series(LineSeries::new(s.points.iter().copied(), style))
        }
        .map_err(err)?;
        drawn
            .label(s.name.as_str())
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 16, y)], style));
    }
    if !series.is_empty() {
        legend(&mut chart)?;
    }
    Ok(())
}

/// Draws side-by-side panels, each a title and its series over x = epoch, as a PNG file's bytes.
pub fn plot_curves(panels: &[(&str, &[Series])]) -> std::io::Result<Vec<u8>> {
    font()?;
    let w = PANEL_W * panels.len().max(1) as u32;
    let mut px = vec![255u8; 3 * w as usize * H as usize];
    {
        let root = BitMapBackend::with_buffer(&mut px, (w, H)).into_drawing_area();
        root.fill(&WHITE).map_err(err)?;
        let areas = root.split_evenly((1, panels.len().max(1)));
        for (area, (title, series)) in areas.iter().zip(panels) {
            curves_panel(area, title, series)?;
        }
        root.present().map_err(err)?;
    }
    encode_png(w, &px)
}

/// Draws grouped bars, one cluster per category (at most [`MAX_CATEGORIES`] drawn), from 0 to
/// `y_max` (the largest value when `None`), as a PNG file's bytes. Category names are written
/// whole under their bars, turned when they do not fit across.
pub fn plot_bars(
    title: &str,
    categories: &[String],
    groups: &[Bars],
    y_max: Option<f64>,
) -> std::io::Result<Vec<u8>> {
    font()?;
    let layout = BarLayout::of(categories, groups.len());
    let (n, w, turned, label_area) = (layout.n, layout.w, layout.turned, layout.label_area);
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
    let h = H + label_area;
    let mut px = vec![255u8; 3 * w as usize * h as usize];
    {
        let root = BitMapBackend::with_buffer(&mut px, (w, h)).into_drawing_area();
        root.fill(&WHITE).map_err(err)?;
        let mut chart = ChartBuilder::on(&root)
            .caption(title, (FONT, 17))
            .margin(10)
            .x_label_area_size(label_area)
            .y_label_area_size(56)
            // Headroom above the tallest bar for the legend, a line per group.
            .build_cartesian_2d(
                0.0..n as f64,
                0.0..top * (1.08 + 0.08 * groups.len() as f64),
            )
            .map_err(err)?;
        chart
            .configure_mesh()
            .disable_x_mesh()
            .x_labels(0)
            .y_labels(6)
            .y_label_formatter(&|v| label(*v))
            .label_style((FONT, 12))
            .max_light_lines(1)
            .light_line_style(GRID)
            .draw()
            .map_err(err)?;
        let k = groups.len().max(1) as f64;
        let bar = 0.8 / k;
        for (g_i, g) in groups.iter().enumerate() {
            let c = colour(g.rgb);
            let rects = g
                .values
                .iter()
                .take(n)
                .enumerate()
                .filter(|(_, v)| v.is_finite())
                .map(move |(i, v)| {
                    let x = i as f64 + 0.1 + bar * g_i as f64;
                    Rectangle::new([(x, 0.0), (x + bar * 0.9, v.clamp(0.0, top))], c.filled())
                });
            chart
                .draw_series(rects)
                .map_err(err)?
                .label(g.name.as_str())
                .legend(move |(x, y)| Rectangle::new([(x, y - 5), (x + 10, y + 5)], c.filled()));
        }
        if !groups.is_empty() {
            legend(&mut chart)?;
        }
        let grey = RGBColor(70, 70, 70);
        for (i, cat) in categories.iter().take(n).enumerate() {
            let (x, y) = chart.backend_coord(&(i as f64 + 0.5, 0.0));
            let style = if turned {
                TextStyle::from((FONT, 12).into_font())
                    .color(&grey)
                    .transform(FontTransform::Rotate270)
                    .pos(plotters::style::text_anchor::Pos::new(
                        plotters::style::text_anchor::HPos::Right,
                        plotters::style::text_anchor::VPos::Center,
                    ))
            } else {
                TextStyle::from((FONT, 12).into_font()).color(&grey).pos(
                    plotters::style::text_anchor::Pos::new(
                        plotters::style::text_anchor::HPos::Center,
                        plotters::style::text_anchor::VPos::Top,
                    ),
                )
            };
            root.draw(&Text::new(cat.clone(), (x, y + 6), style))
                .map_err(err)?;
        }
        root.present().map_err(err)?;
    }
    encode_png_h(w, h, &px)
}

/// Where a bar chart's parts go: categories drawn, width, whether their names are turned
/// upright, and the height of the band under the axis that holds them.
#[derive(Debug, Clone, Copy)]
struct BarLayout {
    n: usize,
    w: u32,
    turned: bool,
    label_area: u32,
}

/// Pixels per character of the 12 px DejaVu Sans labels: the widest, and on average.
const CHAR_W: u32 = 7;
const CHAR_W_MEAN: u32 = 5;
/// Names up to this long widen their slot and are written across; longer ones are turned.
const ACROSS_CHARS: u32 = 16;

impl BarLayout {
    fn of(categories: &[String], groups: usize) -> Self {
        let n = categories.len().clamp(1, MAX_CATEGORIES);
        let longest = categories
            .iter()
            .take(n)
            .map(|c| c.chars().count() as u32)
            .max()
            .unwrap_or(0);
        let bars = 14 * groups.max(1) as u32 + 16;
        let turned = longest > ACROSS_CHARS;
        let slot = if turned {
            bars
        } else {
            bars.max(CHAR_W * longest + 10)
        };
        let label_area = if turned {
            20 + CHAR_W_MEAN * longest.min(48)
        } else {
            30
        };
        BarLayout {
            n,
            w: (80 + n as u32 * slot).max(PANEL_W),
            turned,
            label_area,
        }
    }
}

/// A failed encode is an error: an empty `curves.png` would look like a run with no curves.
fn encode_png(w: u32, rgb: &[u8]) -> std::io::Result<Vec<u8>> {
    encode_png_h(w, H, rgb)
}

fn encode_png_h(w: u32, h: u32, rgb: &[u8]) -> std::io::Result<Vec<u8>> {
    let mut out = Vec::new();
    {
        let mut enc = png::Encoder::new(&mut out, w, h);
        enc.set_color(png::ColorType::Rgb);
        enc.set_depth(png::BitDepth::Eight);
        let mut wr = enc.write_header().map_err(std::io::Error::other)?;
        wr.write_image_data(rgb).map_err(std::io::Error::other)?;
        wr.finish().map_err(std::io::Error::other)?;
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn decode(bytes: Vec<u8>) -> (u32, u32, Vec<u8>) {
        let dec = png::Decoder::new(std::io::Cursor::new(bytes));
        let mut r = dec.read_info().expect("a PNG");
        let mut buf = vec![0; r.output_buffer_size()];
        let info = r.next_frame(&mut buf).expect("one frame");
        (info.width, info.height, buf)
    }

    #[test]
    fn a_plot_is_a_png_of_the_expected_size_with_the_lines_drawn() {
        let s = [Series::new(
            "train loss",
            [200, 0, 0],
            vec![(1.0, 0.7), (2.0, 0.5), (3.0, 0.2)],
        )];
        let (w, h, buf) = decode(plot_curves(&[("loss", &s[..]), ("F1", &s[..])]).unwrap());
        assert_eq!((w, h), (2 * PANEL_W, H));
        let red = buf.chunks_exact(3).filter(|p| p == &[200, 0, 0]).count();
        assert!(red > 200, "the line and legend are drawn: {red} px");
    }

    /// Columns and rows with dark pixels in the band under the x axis (the category names).
    fn ink_extent(buf: &[u8], w: u32, h: u32, label_area: u32) -> (usize, usize) {
        // The axis sits at the chart's margin (10 px) above the label band; skip past it.
        let top = h - label_area - 10 + 3;
        let dark = |x: u32, y: u32| {
            let i = 3 * (y * w + x) as usize;
            buf[i] < 200 && buf[i + 1] < 200 && buf[i + 2] < 200
        };
        let cols = (0..w).filter(|&x| (top..h).any(|y| dark(x, y))).count();
        let rows = (top..h).filter(|&y| (0..w).any(|x| dark(x, y))).count();
        (cols, rows)
    }

    #[test]
    fn category_names_are_written_whole_not_cut_to_a_prefix() {
        let g = [Bars::new("stable", [0, 90, 200], vec![0.4, 0.6])];
        let draw = |names: [&str; 2]| {
            let cats: Vec<String> = names.map(String::from).to_vec();
            let layout = BarLayout::of(&cats, 1);
            let (w, h, buf) = decode(plot_bars("stable fraction", &cats, &g, Some(1.0)).unwrap());
            assert_eq!(w, layout.w);
            let blue = buf.chunks_exact(3).filter(|p| p == &[0, 90, 200]).count();
            assert!(blue > 500, "the bars are drawn: {blue} px");
            (layout, ink_extent(&buf, w, h, layout.label_area))
        };
        // Two tower sizes: both names whole, across (the old 5x7 font cut them to "TOWE").
        let (short, (cols, rows)) = draw(["tower 2", "tower 3"]);
        assert!(!short.turned);
        assert!(cols >= 2 * 30, "two names of 7 characters: {cols} columns");
        assert!(rows <= 16, "one line of text: {rows} rows");
        // Names too long to go across are turned upright and still written whole.
        let (long, (lcols, lrows)) = draw(["tower 2 blocks, stable fraction", "tower 3 blocks"]);
        assert!(long.turned);
        assert!(lrows >= 31 * 4, "31 characters upright: {lrows} rows");
        assert!(
            lcols <= 2 * 16,
            "two upright lines of text: {lcols} columns"
        );
    }
}
