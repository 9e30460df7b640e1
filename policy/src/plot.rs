//! The PNG charts mxt writes (learning curves, BC losses, report charts):
//! a title, labelled axes with tick values, a legend, and curves or bars.
//! Text is drawn with DejaVu Sans compiled into the program (the `dejavu`
//! crate through plotters' `ab_glyph` feature), so no system font is needed.
//!
//! Log-scale charts plot `log10(y)` on a linear axis whose ticks read as
//! powers of ten, which keeps one chart type for both scales.

use std::path::Path;
use std::sync::OnceLock;

use mxt_compiler::atomic::write_atomic;
use mxt_compiler::{Error, Result};
use plotters::coord::Shift;
use plotters::prelude::*;

/// Picture size in pixels.
pub const W: u32 = 960;
pub const H: u32 = 600;
const FONT: &str = "sans-serif";

/// How a series is drawn.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Style {
    /// A thin, light line (raw per-update values behind their smoothing).
    Faint,
    /// A solid line.
    Line,
    /// A solid line with a dot at each point (sparse measurements).
    LinePoints,
}

/// One named curve.
#[derive(Clone, Debug)]
pub struct Series {
    pub name: String,
    pub points: Vec<(f64, f64)>,
    pub color: RGBColor,
    pub style: Style,
}

/// A chart of curves against a shared x axis.
#[derive(Clone, Debug)]
pub struct LineChart {
    pub title: String,
    pub x_label: String,
    pub y_label: String,
    /// Plot `log10(y)` (values below 1e-12 are clamped there).
    pub log_y: bool,
    pub series: Vec<Series>,
}

/// Colours of the curves, in the order charts use them.
pub const TAB_BLUE: RGBColor = RGBColor(31, 119, 180);
pub const TAB_ORANGE: RGBColor = RGBColor(255, 127, 14);
pub const TAB_GREEN: RGBColor = RGBColor(44, 160, 44);

fn err(e: impl std::fmt::Display) -> Error {
    Error::invalid("plot", e.to_string())
}

/// Registers the bundled font once per process.
fn font() -> Result<()> {
    static DONE: OnceLock<bool> = OnceLock::new();
    let ok = *DONE.get_or_init(|| plotters::style::register_font(FONT, FontStyle::Normal, dejavu::sans::regular()).is_ok());
    if ok {
        Ok(())
    } else {
        Err(err("the bundled DejaVu Sans font did not load"))
    }
}

/// Exponential moving average with a window of about `window` points
/// (weight `2 / (window + 1)`), Brax's and TensorBoard's smoothing.
pub fn smooth(points: &[(f64, f64)], window: usize) -> Vec<(f64, f64)> {
    let alpha = 2.0 / (window.max(1) as f64 + 1.0);
    let mut acc: Option<f64> = None;
    points
        .iter()
        .map(|&(x, y)| {
            let s = acc.map_or(y, |a| a + alpha * (y - a));
            acc = Some(s);
            (x, s)
        })
        .collect()
}

/// A smoothing window for `n` raw points: a twentieth of the run, at least 1.
pub fn window_for(n: usize) -> usize {
    (n / 20).max(1)
}

/// A padded `[lo, hi]` that holds every value (a unit range around a single value).
fn span(values: impl Iterator<Item = f64>) -> (f64, f64) {
    let (lo, hi) = values.filter(|v| v.is_finite()).fold((f64::INFINITY, f64::NEG_INFINITY), |(l, h), v| (l.min(v), h.max(v)));
    if !lo.is_finite() {
        return (0.0, 1.0);
    }
    if hi - lo < 1e-12 {
        return (lo - 0.5, hi + 0.5);
    }
    let pad = 0.05 * (hi - lo);
    (lo - pad, hi + pad)
}

/// Tick text of a log10 axis value `v`: `10^v` to two significant digits
/// (`0.001`, `0.063`, `0.4`, `100`), e-notation outside [1e-3, 1e6).
fn log_tick(v: f64) -> String {
    let x = 10f64.powf(v);
    if !(1e-3..1e6).contains(&x) {
        return format!("{x:.1e}");
    }
    let decimals = (1 - x.log10().floor() as i32).max(0) as usize;
    let s = format!("{x:.decimals$}");
    if s.contains('.') {
        s.trim_end_matches('0').trim_end_matches('.').to_string()
    } else {
        s
    }
}

/// Tick text of a linear value: up to three decimals, thousands as `k`,
/// millions as `M` (`0.25`, `20k`, `1.5M`), tiny and huge values in e-notation.
fn lin_tick(v: f64) -> String {
    let short = |x: f64| {
        let s = format!("{x:.3}");
        s.trim_end_matches('0').trim_end_matches('.').to_string()
    };
    let a = v.abs();
    if a != 0.0 && !(1e-3..1e12).contains(&a) {
        format!("{v:.1e}")
    } else if a >= 1e9 {
        format!("{}G", short(v / 1e9))
    } else if a >= 1e6 {
        format!("{}M", short(v / 1e6))
    } else if a >= 1e4 {
        format!("{}k", short(v / 1e3))
    } else {
        short(v)
    }
}

fn draw_lines(root: &DrawingArea<BitMapBackend, Shift>, c: &LineChart) -> Result<()> {
    let ty = |y: f64| if c.log_y { y.max(1e-12).log10() } else { y };
    let series: Vec<(&Series, Vec<(f64, f64)>)> = c
        .series
        .iter()
        .map(|s| (s, s.points.iter().filter(|p| p.0.is_finite() && p.1.is_finite()).map(|&(x, y)| (x, ty(y))).collect()))
        .collect();
    let (x_lo, x_hi) = span(series.iter().flat_map(|(_, p)| p.iter().map(|q| q.0)));
    let (x_lo, x_hi) = if series.iter().all(|(_, p)| p.is_empty()) { (0.0, 1.0) } else { (x_lo.max(0.0).min(x_hi - 1e-9), x_hi) };
    let (y_lo, y_hi) = span(series.iter().flat_map(|(_, p)| p.iter().map(|q| q.1)));
    let mut chart = ChartBuilder::on(root)
        .caption(&c.title, (FONT, 24))
        .margin(16)
        .x_label_area_size(52)
        .y_label_area_size(78)
        .build_cartesian_2d(x_lo..x_hi, y_lo..y_hi)
        .map_err(err)?;
    let y_fmt = |v: &f64| if c.log_y { log_tick(*v) } else { lin_tick(*v) };
    chart
        .configure_mesh()
        .x_desc(&c.x_label)
        .y_desc(&c.y_label)
        .x_label_formatter(&|v| lin_tick(*v))
        .y_label_formatter(&y_fmt)
        .label_style((FONT, 15))
        .axis_desc_style((FONT, 17))
        .light_line_style(RGBColor(235, 235, 235))
        .bold_line_style(RGBColor(205, 205, 205))
        .draw()
        .map_err(err)?;
    for (s, pts) in &series {
        let (color, width) = match s.style {
            Style::Faint => (s.color.mix(0.35), 1),
            Style::Line | Style::LinePoints => (s.color.to_rgba(), 2),
        };
        let line = chart.draw_series(LineSeries::new(pts.clone(), color.stroke_width(width))).map_err(err)?;
        line.label(s.name.clone()).legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 24, y)], color.stroke_width(3)));
        if s.style == Style::LinePoints {
            chart.draw_series(pts.iter().map(|&p| Circle::new(p, 4, s.color.filled()))).map_err(err)?;
        }
    }
    chart
        .configure_series_labels()
        .label_font((FONT, 15))
        .background_style(WHITE.mix(0.85))
        .border_style(RGBColor(160, 160, 160))
        .position(SeriesLabelPosition::UpperRight)
        .draw()
        .map_err(err)?;
    Ok(())
}

/// A white `W x H` picture (RGB, row-major) with `draw` applied.
fn render(draw: impl FnOnce(&DrawingArea<BitMapBackend, Shift>) -> Result<()>) -> Result<Vec<u8>> {
    render_sized((W, H), draw)
}

/// A white picture of `size` pixels (RGB, row-major) with `draw` applied.
fn render_sized(size: (u32, u32), draw: impl FnOnce(&DrawingArea<BitMapBackend, Shift>) -> Result<()>) -> Result<Vec<u8>> {
    font()?;
    let mut rgb = vec![255u8; (size.0 * size.1 * 3) as usize];
    {
        let root = BitMapBackend::with_buffer(&mut rgb, size).into_drawing_area();
        root.fill(&WHITE).map_err(err)?;
        draw(&root)?;
        root.present().map_err(err)?;
    }
    Ok(rgb)
}

/// Renders `c` to RGB pixels, `W x H`, row-major.
pub fn line_chart_rgb(c: &LineChart) -> Result<Vec<u8>> {
    render(|root| draw_lines(root, c))
}

/// Writes `c` to `path` as PNG, atomically.
pub fn write_line_chart(path: &Path, c: &LineChart) -> Result<()> {
    write_atomic(path, &png_rgb(W, H, &line_chart_rgb(c)?))
}

/// A bar chart: one labelled bar per category, its value printed above it.
#[derive(Clone, Debug)]
pub struct BarChart {
    pub title: String,
    pub y_label: String,
    pub bars: Vec<(String, f64)>,
}

/// Renders `c` to RGB pixels, `W x H`.
pub fn bar_chart_rgb(c: &BarChart) -> Result<Vec<u8>> {
    render(|root| draw_bars(root, c))
}

fn draw_bars(root: &DrawingArea<BitMapBackend, Shift>, c: &BarChart) -> Result<()> {
    let n = c.bars.len().max(1);
    // Zero is in the range, so every bar has its base.
    let (lo, hi) = span(c.bars.iter().map(|b| b.1).chain([0.0]));
    let names: Vec<String> = c.bars.iter().map(|b| b.0.clone()).collect();
    let mut chart = ChartBuilder::on(root)
        .caption(&c.title, (FONT, 24))
        .margin(16)
        .x_label_area_size(52)
        .y_label_area_size(78)
        .build_cartesian_2d(-0.5..n as f64 - 0.5, lo..hi)
        .map_err(err)?;
    let x_fmt = |v: &f64| {
        let i = v.round();
        if (v - i).abs() < 1e-6 && i >= 0.0 {
            names.get(i as usize).cloned().unwrap_or_default()
        } else {
            String::new()
        }
    };
    chart
        .configure_mesh()
        .disable_x_mesh()
        .x_labels(n)
        .x_label_formatter(&x_fmt)
        .y_desc(&c.y_label)
        .y_label_formatter(&|v| lin_tick(*v))
        .label_style((FONT, 15))
        .axis_desc_style((FONT, 17))
        .light_line_style(RGBColor(235, 235, 235))
        .bold_line_style(RGBColor(205, 205, 205))
        .draw()
        .map_err(err)?;
    for (i, (_, v)) in c.bars.iter().enumerate() {
        if !v.is_finite() {
            continue;
        }
        let x = i as f64;
        chart.draw_series([Rectangle::new([(x - 0.35, 0.0), (x + 0.35, *v)], TAB_BLUE.filled())]).map_err(err)?;
        // The value above the bar (below it when negative), centred by pixel offset.
        let text = lin_tick(*v);
        let dy = if *v >= 0.0 { -20 } else { 4 };
        let label = EmptyElement::at((x, *v)) + Text::new(text.clone(), (-4 * text.len() as i32, dy), (FONT, 15).into_font());
        chart.draw_series([label]).map_err(err)?;
    }
    Ok(())
}

/// Writes `c` to `path` as PNG, atomically.
pub fn write_bar_chart(path: &Path, c: &BarChart) -> Result<()> {
    write_atomic(path, &png_rgb(W, H, &bar_chart_rgb(c)?))
}

/// Heatmaps side by side sharing row and column labels and one colour
/// scale (viridis), with a colour bar: attention maps along a rollout.
#[derive(Clone, Debug)]
pub struct HeatmapStrip {
    pub title: String,
    /// What a row and a column are (axis descriptions).
    pub row_desc: String,
    pub col_desc: String,
    pub row_labels: Vec<String>,
    pub col_labels: Vec<String>,
    /// Per panel: its caption and `rows x cols` values, row-major.
    pub panels: Vec<(String, Vec<f64>)>,
    /// The colour scale's ends; values outside are drawn at the nearer end.
    pub range: (f64, f64),
    /// What the colour means (the colour bar's label).
    pub scale_label: String,
}

/// Pixel geometry of a [`HeatmapStrip`]: the cells stay square-ish and
/// readable for a 5-row ant and a 40-row centipede, and a panel of 1000
/// time steps gets one pixel per step.
struct StripLayout {
    cell: (u32, u32),
    left: u32,
    top: u32,
    gap: u32,
    size: (u32, u32),
    /// Column labels drawn rotated, one per column (else a sparse horizontal subset).
    rotated: bool,
}

const HEAT_LABEL_PX: u32 = 13;

fn text_px(s: &str) -> u32 {
    // DejaVu Sans at 13 px averages about 7 px per character.
    7 * s.chars().count() as u32 + 4
}

impl HeatmapStrip {
    fn check(&self) -> Result<(usize, usize)> {
        let (r, c) = (self.row_labels.len(), self.col_labels.len());
        if r == 0 || c == 0 || self.panels.is_empty() {
            return Err(err(format!("heatmap '{}': no rows, columns or panels", self.title)));
        }
        if let Some((name, v)) = self.panels.iter().find(|(_, v)| v.len() != r * c) {
            return Err(err(format!("heatmap '{}': panel '{name}' has {} values; expected {r} x {c}", self.title, v.len())));
        }
        if !(self.range.0.is_finite() && self.range.1.is_finite() && self.range.1 > self.range.0) {
            return Err(err(format!("heatmap '{}': colour range {:?} is empty", self.title, self.range)));
        }
        Ok((r, c))
    }

    fn layout(&self, rows: usize, cols: usize) -> StripLayout {
        let p = self.panels.len() as u32;
        let cw = (1500 / (cols as u32 * p)).clamp(1, 28);
        let ch = (520 / rows as u32).clamp(6, 28);
        let rotated = cols <= 48 && cw >= 10;
        let longest = |v: &[String]| v.iter().map(|s| text_px(s)).max().unwrap_or(0);
        let left = longest(&self.row_labels) + 40;
        let top = 76;
        let bottom = if rotated { longest(&self.col_labels) } else { 22 } + 44;
        let gap = 28;
        let bar = 110;
        let panels_w = p * cols as u32 * cw + (p - 1) * gap;
        let w = (left + panels_w + gap + bar).max(text_px(&self.title) * 2 + 40);
        let h = top + rows as u32 * ch + bottom;
        StripLayout { cell: (cw, ch), left, top, gap, size: (w, h), rotated }
    }
}

/// Renders `c` to RGB pixels; returns `(width, height, rgb)`.
pub fn heatmap_strip_rgb(c: &HeatmapStrip) -> Result<(u32, u32, Vec<u8>)> {
    use plotters::style::colors::colormaps::ViridisRGB;
    let (rows, cols) = c.check()?;
    let l = c.layout(rows, cols);
    let colour = |v: f64| -> RGBColor {
        let v = if v.is_finite() { v } else { c.range.0 };
        ViridisRGB::get_color_normalized(v.clamp(c.range.0, c.range.1), c.range.0, c.range.1)
    };
    let rgb = render_sized(l.size, |root| {
        // Made inside: a font is looked up when made, and render_sized registers it first.
        let label = (FONT, HEAT_LABEL_PX as f64).into_font().color(&BLACK);
        let draw_err = |e: DrawingAreaErrorKind<_>| err(e);
        root.draw(&Text::new(c.title.clone(), (l.left as i32, 14), (FONT, 22).into_font())).map_err(draw_err)?;
        let (cw, ch) = (l.cell.0 as i32, l.cell.1 as i32);
        let panel_w = cols as i32 * cw;
        let y0 = l.top as i32;
        for (k, (caption, values)) in c.panels.iter().enumerate() {
            let x0 = l.left as i32 + k as i32 * (panel_w + l.gap as i32);
            root.draw(&Text::new(caption.clone(), (x0, y0 - 22), (FONT, 15).into_font())).map_err(draw_err)?;
            for r in 0..rows {
                for q in 0..cols {
                    let (x, y) = (x0 + q as i32 * cw, y0 + r as i32 * ch);
                    root.draw(&Rectangle::new([(x, y), (x + cw, y + ch)], colour(values[r * cols + q]).filled())).map_err(draw_err)?;
                }
            }
            root.draw(&Rectangle::new([(x0, y0), (x0 + panel_w, y0 + rows as i32 * ch)], BLACK.stroke_width(1))).map_err(draw_err)?;
            // Column labels under every panel; row labels left of the first.
            let yb = y0 + rows as i32 * ch + 4;
            if l.rotated {
                let rot = label.clone().transform(FontTransform::Rotate90);
                for (q, s) in c.col_labels.iter().enumerate() {
                    let x = x0 + q as i32 * cw + cw / 2 + HEAT_LABEL_PX as i32 / 2;
                    root.draw(&Text::new(s.clone(), (x, yb), rot.clone())).map_err(draw_err)?;
                }
            } else {
                let every = cols.div_ceil(8).max(1);
                for q in (0..cols).step_by(every) {
                    let x = x0 + q as i32 * cw;
                    root.draw(&Rectangle::new([(x, yb - 4), (x + 1, yb)], BLACK.filled())).map_err(draw_err)?;
                    root.draw(&Text::new(c.col_labels[q].clone(), (x - 4, yb + 2), label.clone())).map_err(draw_err)?;
                }
            }
            if k == 0 {
                for (r, s) in c.row_labels.iter().enumerate() {
                    let y = y0 + r as i32 * ch + ch / 2 - HEAT_LABEL_PX as i32 / 2;
                    root.draw(&Text::new(s.clone(), (x0 - text_px(s) as i32 - 2, y), label.clone())).map_err(draw_err)?;
                }
            }
        }
        // Axis descriptions: the row one rotated along the left edge, the column one centred below.
        let desc = (FONT, 16).into_font();
        let mid_y = y0 + rows as i32 * ch / 2 + text_px(&c.row_desc) as i32 / 2;
        root.draw(&Text::new(c.row_desc.clone(), (6, mid_y), desc.clone().transform(FontTransform::Rotate270))).map_err(draw_err)?;
        let strip_w = c.panels.len() as i32 * (panel_w + l.gap as i32) - l.gap as i32;
        let xd = l.left as i32 + strip_w / 2 - text_px(&c.col_desc) as i32 / 2;
        root.draw(&Text::new(c.col_desc.clone(), (xd, l.size.1 as i32 - 24), desc.clone())).map_err(draw_err)?;
        // The colour bar, low at the bottom, with its ends and middle labelled.
        let xb = l.left as i32 + strip_w + l.gap as i32;
        let hb = rows as i32 * ch;
        for i in 0..hb {
            let v = c.range.1 - (c.range.1 - c.range.0) * i as f64 / (hb - 1).max(1) as f64;
            root.draw(&Rectangle::new([(xb, y0 + i), (xb + 16, y0 + i + 1)], colour(v).filled())).map_err(draw_err)?;
        }
        for (f, v) in [(0.0, c.range.1), (0.5, 0.5 * (c.range.0 + c.range.1)), (1.0, c.range.0)] {
            let y = y0 + (f * (hb - 1) as f64) as i32 - HEAT_LABEL_PX as i32 / 2;
            root.draw(&Text::new(lin_tick(v), (xb + 20, y), label.clone())).map_err(draw_err)?;
        }
        root.draw(&Text::new(c.scale_label.clone(), (xb, y0 - 22), (FONT, 15).into_font())).map_err(draw_err)?;
        Ok(())
    })?;
    Ok((l.size.0, l.size.1, rgb))
}

/// Writes `c` to `path` as PNG, atomically.
pub fn write_heatmap_strip(path: &Path, c: &HeatmapStrip) -> Result<()> {
    let (w, h, rgb) = heatmap_strip_rgb(c)?;
    write_atomic(path, &png_rgb(w, h, &rgb))
}

/// A minimal PNG encoder: 8-bit RGB, no filtering, zlib via miniz_oxide.
pub fn png_rgb(w: u32, h: u32, rgb: &[u8]) -> Vec<u8> {
    let stride = 3 * w as usize;
    let mut raw = Vec::with_capacity((stride + 1) * h as usize);
    for row in rgb.chunks_exact(stride) {
        raw.push(0); // filter: none
        raw.extend_from_slice(row);
    }
    let z = miniz_oxide::deflate::compress_to_vec_zlib(&raw, 6);
    let mut ihdr = Vec::with_capacity(13);
    ihdr.extend_from_slice(&w.to_be_bytes());
    ihdr.extend_from_slice(&h.to_be_bytes());
    ihdr.extend_from_slice(&[8, 2, 0, 0, 0]);
    let mut png = b"\x89PNG\r\n\x1a\n".to_vec();
    for (kind, data) in [(b"IHDR", ihdr.as_slice()), (b"IDAT", z.as_slice()), (b"IEND", &[][..])] {
        png.extend_from_slice(&(data.len() as u32).to_be_bytes());
        let start = png.len();
        png.extend_from_slice(kind);
        png.extend_from_slice(data);
        let crc = crc32(&png[start..]);
        png.extend_from_slice(&crc.to_be_bytes());
    }
    png
}

fn crc32(data: &[u8]) -> u32 {
    let mut c = 0xFFFF_FFFFu32;
    for &x in data {
        c ^= u32::from(x);
        for _ in 0..8 {
            c = if c & 1 != 0 { 0xEDB8_8320 ^ (c >> 1) } else { c >> 1 };
        }
    }
    !c
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Dark (text or axis) pixels in the rectangle `[x0, x1) x [y0, y1)`.
    fn dark(rgb: &[u8], (x0, x1): (u32, u32), (y0, y1): (u32, u32)) -> usize {
        (y0..y1).flat_map(|y| (x0..x1).map(move |x| ((y * W + x) * 3) as usize)).filter(|&i| rgb[i..i + 3].iter().all(|&c| c < 100)).count()
    }

    fn chart(log_y: bool) -> LineChart {
        let raw: Vec<(f64, f64)> = (0..60).map(|i| (1000.0 * i as f64, 1.0 / (1.0 + i as f64) + 0.05 * ((i * 7) % 5) as f64)).collect();
        LineChart {
            title: "Test chart".into(),
            x_label: "environment steps".into(),
            y_label: "distance".into(),
            log_y,
            series: vec![
                Series { name: "raw".into(), points: raw.clone(), color: TAB_BLUE, style: Style::Faint },
                Series { name: "smoothed".into(), points: smooth(&raw, 5), color: TAB_BLUE, style: Style::Line },
                Series {
                    name: "evaluation".into(),
                    points: vec![(10_000.0, 0.3), (50_000.0, 0.08)],
                    color: TAB_ORANGE,
                    style: Style::LinePoints,
                },
            ],
        }
    }

    #[test]
    fn heatmap_strips_draw_cells_labels_and_a_colour_bar() {
        let labels: Vec<String> = ["torso", "hip_1", "ankle_1", "goal"].iter().map(|s| s.to_string()).collect();
        let panel = |t: f64| (0..16).map(|i| (i as f64 * 0.05 + t).min(1.0)).collect::<Vec<f64>>();
        let strip = HeatmapStrip {
            title: "attention".into(),
            row_desc: "query row".into(),
            col_desc: "key row".into(),
            row_labels: labels.clone(),
            col_labels: labels,
            panels: vec![("step 0".into(), panel(0.0)), ("step 9".into(), panel(0.2))],
            range: (0.0, 1.0),
            scale_label: "weight".into(),
        };
        let (w, h, rgb) = heatmap_strip_rgb(&strip).unwrap();
        assert_eq!(rgb.len(), (w * h * 3) as usize);
        let coloured = rgb.chunks_exact(3).filter(|p| p.iter().max().unwrap() - p.iter().min().unwrap() > 60).count();
        assert!(coloured > 2000, "{coloured} coloured pixels");
        let mut bad = strip.clone();
        bad.panels[1].1.pop();
        assert!(heatmap_strip_rgb(&bad).unwrap_err().to_string().contains("panel 'step 9' has 15 values"));
    }

    #[test]
    fn crc_matches_the_standard_check_value() {
        // The CRC-32 check value of "123456789".
        assert_eq!(crc32(b"123456789"), 0xCBF4_3926);
    }

    #[test]
    fn charts_have_text_in_the_title_and_axis_areas() {
        for log_y in [false, true] {
            let rgb = line_chart_rgb(&chart(log_y)).unwrap();
            // Title strip, y-axis label area (tick values and description), x-axis label area.
            assert!(dark(&rgb, (W / 3, 2 * W / 3), (0, 44)) > 80, "title text (log_y {log_y})");
            assert!(dark(&rgb, (0, 80), (60, H - 70)) > 150, "y-axis text (log_y {log_y})");
            assert!(dark(&rgb, (100, W - 20), (H - 52, H)) > 150, "x-axis text (log_y {log_y})");
            // The curves are drawn in their colours, and the legend box holds its text.
            assert!(rgb.chunks_exact(3).any(|p| p == [31, 119, 180]) && rgb.chunks_exact(3).any(|p| p == [255, 127, 14]));
            assert!(dark(&rgb, (W - 260, W - 20), (40, 160)) > 60, "legend text (log_y {log_y})");
        }
        // A chart without its text has none of it: the check can fail.
        let mut bare = chart(false);
        (bare.title, bare.x_label, bare.y_label) = (String::new(), String::new(), String::new());
        let rgb = line_chart_rgb(&bare).unwrap();
        assert!(dark(&rgb, (W / 3, 2 * W / 3), (0, 30)) < 5);
    }

    #[test]
    fn png_round_trips_and_bars_label_their_categories() {
        let c = BarChart { title: "Bars".into(), y_label: "distance".into(), bars: vec![("expert".into(), 0.05), ("mlp".into(), 0.4)] };
        let rgb = bar_chart_rgb(&c).unwrap();
        assert!(dark(&rgb, (100, W - 20), (H - 52, H)) > 40, "category names");
        assert!(rgb.chunks_exact(3).any(|p| p == [31, 119, 180]), "bars");
        let png = png_rgb(W, H, &rgb);
        assert!(png.starts_with(b"\x89PNG\r\n\x1a\n"));
        // The pixels decode back from the IDAT chunk (length at byte 33, data from 41).
        let idat_len = u32::from_be_bytes(png[33..37].try_into().unwrap()) as usize;
        assert_eq!(&png[37..41], b"IDAT");
        let raw = miniz_oxide::inflate::decompress_to_vec_zlib(&png[41..41 + idat_len]).unwrap();
        assert_eq!(raw.len(), (W * 3 + 1) as usize * H as usize);
        assert_eq!(&raw[1..W as usize * 3 + 1], &rgb[..W as usize * 3]);
    }

    #[test]
    fn smoothing_follows_the_mean_and_ticks_read_plainly() {
        let s = smooth(&[(0.0, 0.0), (1.0, 10.0), (2.0, 10.0)], 1);
        assert_eq!(s, vec![(0.0, 0.0), (1.0, 10.0), (2.0, 10.0)]);
        let s = smooth(&[(0.0, 0.0), (1.0, 3.0)], 2);
        assert!((s[1].1 - 2.0).abs() < 1e-12);
        assert_eq!(
            (log_tick(-3.0), log_tick(-1.0), log_tick(0.0), log_tick(2.0)),
            ("0.001".into(), "0.1".into(), "1".into(), "100".into())
        );
        assert_eq!((log_tick(-0.4), log_tick(-1.2), log_tick(-5.0)), ("0.4".into(), "0.063".into(), "1.0e-5".into()));
        assert_eq!((lin_tick(0.25), lin_tick(2.0), lin_tick(2500.0)), ("0.25".into(), "2".into(), "2500".into()));
        assert_eq!((lin_tick(20000.0), lin_tick(1.5e6), lin_tick(-3e9)), ("20k".into(), "1.5M".into(), "-3G".into()));
    }
}
