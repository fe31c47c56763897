//! PNG plots of simulated flights: one scenario flown by several
//! controllers, as three pictures (x-y path, position and attitude against
//! time, inputs against their limits).
//!
//! Everything is drawn by `plotters` into an RGB buffer and encoded with
//! `png`, so a picture is a pure function of its data: the same flights give
//! byte-identical files. Text uses Noto Sans, embedded in the binary (the
//! `ttf-noto-sans` crate), laid out with `ab_glyph` by [`Backend`], so no
//! system font is needed. Files are written atomically (a temporary
//! file in the same directory, then a rename).
//!
//! The helpers ([`render_png`], [`write_atomic`], [`controller_color`], ...)
//! are public for the HTML report, which draws its grid pictures the same
//! way.

use super::flight::{Flight, Limits, Record};
use super::plant::idx;
use super::scenario::{ControllerKind, Scenario};
use super::tables::NU;
use plotters::coord::Shift;
use plotters::prelude::*;
use std::error::Error;
use std::path::{Path, PathBuf};

/// Width of every picture, px.
pub const WIDTH: u32 = 1200;
/// Height of every picture, px.
pub const HEIGHT: u32 = 800;

/// The font family every text is drawn in (registered by [`render_png`]).
pub const FONT: &str = "sans-serif";

/// Why a picture cannot be made or written. Every message names the file.
#[derive(Debug, thiserror::Error)]
pub enum PlotError {
    /// Drawing failed.
    #[error("{file}: cannot draw: {cause}")]
    Draw {
        /// The picture (file name).
        file: String,
        /// Cause (one line).
        cause: String,
    },
    /// There is nothing to draw.
    #[error("{file}: nothing to plot: {cause}")]
    Empty {
        /// The picture (file name).
        file: String,
        /// Cause (one line).
        cause: String,
    },
    /// Writing failed.
    #[error("{path}: cannot write: {source}")]
    Write {
        /// Target file.
        path: PathBuf,
        /// Cause.
        source: std::io::Error,
    },
}

/// What a drawing closure returns.
pub type DrawResult = Result<(), Box<dyn Error>>;

/// The canvas a drawing closure draws on.
pub type Canvas<'a> = DrawingArea<Backend<'a>, Shift>;

mod backend;
use backend::font;
pub use backend::Backend;

/// Draws a `width x height` picture with `draw` and encodes it as PNG
/// (8-bit RGB, no metadata chunks). `file` names the picture in errors.
pub fn render_png(
    file: &str,
    (width, height): (u32, u32),
    draw: impl FnOnce(&Canvas<'_>) -> DrawResult,
) -> Result<Vec<u8>, PlotError> {
    let fail = |cause: String| PlotError::Draw {
        file: file.to_string(),
        cause,
    };
    font().map_err(fail)?;
    let len = (width as usize)
        .checked_mul(height as usize)
        .and_then(|n| n.checked_mul(3))
        .filter(|n| *n > 0)
        .ok_or_else(|| fail(format!("bad size {width}x{height}")))?;
    let mut buf = vec![0u8; len];
    {
        let inner = BitMapBackend::with_buffer_and_format(&mut buf, (width, height))
            .map_err(|e| fail(e.to_string()))?;
        let root = Backend { inner }.into_drawing_area();
        root.fill(&WHITE).map_err(|e| fail(e.to_string()))?;
        draw(&root).map_err(|e| fail(one_line(&e.to_string())))?;
        root.present().map_err(|e| fail(e.to_string()))?;
    }
    encode_png(&buf, width, height).map_err(fail)
}

fn encode_png(rgb: &[u8], width: u32, height: u32) -> Result<Vec<u8>, String> {
    let mut out = Vec::new();
    let mut enc = png::Encoder::new(&mut out, width, height);
    enc.set_color(png::ColorType::Rgb);
    enc.set_depth(png::BitDepth::Eight);
    enc.set_compression(png::Compression::Balanced);
    let mut w = enc.write_header().map_err(|e| e.to_string())?;
    w.write_image_data(rgb).map_err(|e| e.to_string())?;
    w.finish().map_err(|e| e.to_string())?;
    Ok(out)
}

fn one_line(s: &str) -> String {
    s.split_whitespace().collect::<Vec<_>>().join(" ")
}

/// Writes `bytes` to `path` atomically: a temporary file in the same
/// directory, then a rename over `path`.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<(), PlotError> {
    let err = |source| PlotError::Write {
        path: path.to_path_buf(),
        source,
    };
    let name = path.file_name().ok_or_else(|| {
        err(std::io::Error::new(
            std::io::ErrorKind::InvalidInput,
            "not a file name",
        ))
    })?;
    let mut tmp_name = std::ffi::OsString::from(".");
    tmp_name.push(name);
    tmp_name.push(format!(".tmp{}", std::process::id()));
    let tmp = path.with_file_name(tmp_name);
    if let Err(e) = std::fs::write(&tmp, bytes).and_then(|()| std::fs::rename(&tmp, path)) {
        let _ = std::fs::remove_file(&tmp);
        return Err(err(e));
    }
    Ok(())
}

/// The colour of a controller, the same in every picture.
pub fn controller_color(kind: ControllerKind) -> RGBColor {
    match kind {
        ControllerKind::HoverLqr => RGBColor(31, 119, 180),
        ControllerKind::ScheduledLqr => RGBColor(255, 127, 14),
        ControllerKind::MpcAdmm => RGBColor(44, 160, 44),
        ControllerKind::MpcClarabel => RGBColor(214, 39, 40),
        ControllerKind::MpcAdmmPoint => RGBColor(148, 103, 189),
    }
}

/// Line width of a controller, px: the Clarabel MPC is thin so that the
/// ADMM MPC it usually covers stays visible.
fn controller_width(kind: ControllerKind) -> u32 {
    if kind == ControllerKind::MpcClarabel {
        1
    } else {
        2
    }
}

/// Colour of references.
pub const REFERENCE: RGBColor = RGBColor(0, 0, 0);
/// Colour of limits.
pub const LIMIT: RGBColor = RGBColor(110, 110, 110);

/// One entry of a legend strip.
pub struct LegendEntry {
    /// Text.
    pub label: String,
    /// Line colour.
    pub color: RGBColor,
    /// Dashed line.
    pub dashed: bool,
}

/// Splits a title (top 44 px) and a legend strip (next 30 px) off `root`,
/// draws them, and returns the remaining area.
pub fn frame<'a>(
    root: &Canvas<'a>,
    title: &str,
    legend: &[LegendEntry],
) -> Result<Canvas<'a>, Box<dyn Error>> {
    let (top, rest) = root.split_vertically(44);
    top.draw(&Text::new(
        title.to_string(),
        (16, 10),
        (FONT, 26).into_font().color(&BLACK),
    ))?;
    if legend.is_empty() {
        return Ok(rest);
    }
    let (strip, rest) = rest.split_vertically(30);
    let style = TextStyle::from((FONT, 18).into_font()).color(&BLACK);
    let mut x = 24;
    for e in legend {
        let y = 14;
        let line = e.color.stroke_width(3);
        if e.dashed {
            strip.draw(&PathElement::new(vec![(x, y), (x + 10, y)], line))?;
            strip.draw(&PathElement::new(vec![(x + 18, y), (x + 28, y)], line))?;
        } else {
            strip.draw(&PathElement::new(vec![(x, y), (x + 28, y)], line))?;
        }
        strip.draw(&Text::new(e.label.clone(), (x + 36, y - 10), style.clone()))?;
        let (w, _) = strip.estimate_text_size(&e.label, &style)?;
        x += 36 + w as i32 + 30;
    }
    Ok(rest)
}

/// `(min, max)` of the finite values, widened to at least `min_span` and
/// padded by 5 % on each side; `(-1, 1)` without finite values.
pub fn padded_range(values: impl IntoIterator<Item = f64>, min_span: f64) -> (f64, f64) {
    let (lo, hi) = values
        .into_iter()
        .filter(|v| v.is_finite())
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), v| {
            (lo.min(v), hi.max(v))
        });
    if lo > hi {
        return (-1.0, 1.0);
    }
    let mid = 0.5 * (lo + hi);
    let half = (0.5 * (hi - lo)).max(0.5 * min_span.abs()).max(1e-12);
    (mid - 1.05 * half, mid + 1.05 * half)
}

/// At most about `max` points of a time series, keeping the minimum and
/// maximum of every bucket so that spikes survive; non-finite points are
/// dropped.
pub fn decimate(points: &[(f64, f64)], max: usize) -> Vec<(f64, f64)> {
    let finite = points
        .iter()
        .filter(|(x, y)| x.is_finite() && y.is_finite());
    if points.len() <= max.max(4) {
        return finite.copied().collect();
    }
    let bucket = points.len().div_ceil(max.max(4) / 2);
    let mut out = Vec::with_capacity(max + 2);
    for chunk in points.chunks(bucket) {
        let good: Vec<&(f64, f64)> = chunk
            .iter()
            .filter(|(x, y)| x.is_finite() && y.is_finite())
            .collect();
        let (Some(lo), Some(hi)) = (
            good.iter().min_by(|a, b| a.1.total_cmp(&b.1)),
            good.iter().max_by(|a, b| a.1.total_cmp(&b.1)),
        ) else {
            continue;
        };
        if lo.0 <= hi.0 {
            out.extend([**lo, **hi]);
        } else {
            out.extend([**hi, **lo]);
        }
    }
    out
}

/// Points kept per time series.
const SERIES_POINTS: usize = 2400;

/// One curve of a time-series panel.
struct Curve {
    points: Vec<(f64, f64)>,
    color: RGBColor,
    width: u32,
    dashed: bool,
}

/// A time-series panel.
struct Panel<'s> {
    caption: String,
    y_desc: &'s str,
    curves: Vec<Curve>,
    /// Horizontal lines (limits), drawn dashed in [`LIMIT`].
    lines: Vec<f64>,
    /// Smallest y span shown.
    min_span: f64,
    /// Values the y range must include (besides the data).
    include: Vec<f64>,
}

fn draw_panel(area: &Canvas<'_>, t_end: f64, p: &Panel<'_>) -> DrawResult {
    let (y0, y1) = padded_range(
        p.curves
            .iter()
            .flat_map(|c| c.points.iter().map(|q| q.1))
            .chain(p.include.iter().copied()),
        p.min_span,
    );
    let mut chart = ChartBuilder::on(area)
        .caption(&p.caption, (FONT, 18))
        .margin(8)
        .x_label_area_size(36)
        .y_label_area_size(72)
        .build_cartesian_2d(0.0..t_end.max(1e-9), y0..y1)?;
    chart
        .configure_mesh()
        .x_desc("t (s)")
        .y_desc(p.y_desc)
        .label_style((FONT, 14))
        .axis_desc_style((FONT, 15))
        .light_line_style(WHITE.mix(0.0))
        .bold_line_style(BLACK.mix(0.12))
        .draw()?;
    for &v in &p.lines {
        if v > y0 && v < y1 {
            chart.draw_series(DashedLineSeries::new(
                [(0.0, v), (t_end, v)],
                8,
                5,
                LIMIT.stroke_width(2),
            ))?;
        }
    }
    for c in &p.curves {
        let style = c.color.stroke_width(c.width);
        if c.dashed {
            chart.draw_series(DashedLineSeries::new(c.points.iter().copied(), 7, 5, style))?;
        } else {
            chart.draw_series(LineSeries::new(c.points.iter().copied(), style))?;
        }
    }
    Ok(())
}

fn series(records: &[Record], f: impl Fn(&Record) -> f64) -> Vec<(f64, f64)> {
    let all: Vec<(f64, f64)> = records.iter().map(|r| (r.t, f(r))).collect();
    decimate(&all, SERIES_POINTS)
}

fn legend(flights: &[Flight], reference: bool, limits: bool) -> Vec<LegendEntry> {
    let mut v: Vec<LegendEntry> = flights
        .iter()
        .map(|f| LegendEntry {
            label: f.controller.name().to_string(),
            color: controller_color(f.controller),
            dashed: false,
        })
        .collect();
    if reference {
        v.push(LegendEntry {
            label: "reference".into(),
            color: REFERENCE,
            dashed: true,
        });
    }
    if limits {
        v.push(LegendEntry {
            label: "limit".into(),
            color: LIMIT,
            dashed: true,
        });
    }
    v
}

fn controller_curve(f: &Flight, points: Vec<(f64, f64)>) -> Curve {
    Curve {
        points,
        color: controller_color(f.controller),
        width: controller_width(f.controller),
        dashed: false,
    }
}

fn end_time(flights: &[Flight]) -> f64 {
    flights
        .iter()
        .map(|f| {
            f.records
                .last()
                .map_or(0.0, |r| r.t + 1.0 / f.rate_hz.max(1e-9))
        })
        .filter(|t| t.is_finite())
        .fold(0.0, f64::max)
}

/// Makes the three pictures of `scenario` flown by `flights` in memory:
/// `(file name, PNG bytes)` for `<scenario>-xy.png`,
/// `<scenario>-position.png` and `<scenario>-inputs.png`. `input_names`
/// labels the inputs (volts).
pub fn render_plots(
    scenario: &Scenario,
    flights: &[Flight],
    limits: &Limits,
    input_names: &[String],
) -> Result<Vec<(String, Vec<u8>)>, PlotError> {
    let names = [
        format!("{}-xy.png", scenario.name),
        format!("{}-position.png", scenario.name),
        format!("{}-inputs.png", scenario.name),
    ];
    let Some(first) = flights.iter().find(|f| !f.records.is_empty()) else {
        return Err(PlotError::Empty {
            file: names[0].clone(),
            cause: format!("scenario '{}' has no flight with records", scenario.name),
        });
    };
    let size = (WIDTH, HEIGHT);
    let xy = render_png(&names[0], size, |root| {
        xy_plot(root, scenario, flights, first)
    })?;
    let pos = render_png(&names[1], size, |root| {
        position_plot(root, scenario, flights, first)
    })?;
    let inputs = render_png(&names[2], size, |root| {
        inputs_plot(root, scenario, flights, limits, input_names)
    })?;
    Ok(names.into_iter().zip([xy, pos, inputs]).collect())
}

/// Writes the three pictures of [`render_plots`] into `dir` (created if
/// missing) and returns their paths.
pub fn write_plots(
    dir: &Path,
    scenario: &Scenario,
    flights: &[Flight],
    limits: &Limits,
    input_names: &[String],
) -> Result<Vec<PathBuf>, PlotError> {
    let pictures = render_plots(scenario, flights, limits, input_names)?;
    std::fs::create_dir_all(dir).map_err(|source| PlotError::Write {
        path: dir.to_path_buf(),
        source,
    })?;
    pictures
        .into_iter()
        .map(|(name, bytes)| {
            let path = dir.join(name);
            write_atomic(&path, &bytes)?;
            Ok(path)
        })
        .collect()
}

fn xy_plot(
    root: &Canvas<'_>,
    scenario: &Scenario,
    flights: &[Flight],
    first: &Flight,
) -> DrawResult {
    let area = frame(
        root,
        &format!("{}: path in the x-y plane", scenario.name),
        &legend(flights, true, false),
    )?;
    let reference: Vec<(f64, f64)> = first
        .records
        .iter()
        .map(|r| (r.reference.position[0], r.reference.position[1]))
        .collect();
    let paths: Vec<(&Flight, Vec<(f64, f64)>)> = flights
        .iter()
        .map(|f| {
            let p = f
                .records
                .iter()
                .map(|r| (r.x[idx::X], r.x[idx::Y]))
                .collect();
            (f, p)
        })
        .collect();
    let all = || {
        reference
            .iter()
            .chain(paths.iter().flat_map(|(_, p)| p.iter()))
            .copied()
    };
    let (mut x0, mut x1) = padded_range(all().map(|p| p.0), 2e-3);
    let (mut y0, mut y1) = padded_range(all().map(|p| p.1), 2e-3);
    // equal scales: widen the narrower range to the plotting area's aspect
    let (margin, left, bottom) = (12, 84, 44);
    let (w, h) = area.dim_in_pixel();
    let pw = (w as f64 - 2.0 * margin as f64 - left as f64).max(1.0);
    let ph = (h as f64 - 2.0 * margin as f64 - bottom as f64).max(1.0);
    let scale = ((x1 - x0) / pw).max((y1 - y0) / ph);
    let (cx, cy) = (0.5 * (x0 + x1), 0.5 * (y0 + y1));
    (x0, x1) = (cx - 0.5 * scale * pw, cx + 0.5 * scale * pw);
    (y0, y1) = (cy - 0.5 * scale * ph, cy + 0.5 * scale * ph);
    let mut chart = ChartBuilder::on(&area)
        .margin(margin)
        .x_label_area_size(bottom)
        .y_label_area_size(left)
        .build_cartesian_2d(x0..x1, y0..y1)?;
    chart
        .configure_mesh()
        .x_desc("X (m)")
        .y_desc("Y (m)")
        .label_style((FONT, 15))
        .axis_desc_style((FONT, 17))
        .light_line_style(WHITE.mix(0.0))
        .bold_line_style(BLACK.mix(0.12))
        .draw()?;
    chart.draw_series(DashedLineSeries::new(
        decimate_path(&reference),
        8,
        6,
        REFERENCE.stroke_width(2),
    ))?;
    for (f, p) in &paths {
        let color = controller_color(f.controller);
        chart.draw_series(LineSeries::new(
            decimate_path(p),
            color.stroke_width(controller_width(f.controller)),
        ))?;
        // start: open circle, end: filled circle
        if let (Some(a), Some(b)) = (p.first(), p.last()) {
            chart.draw_series([
                Circle::new(*a, 6, color.stroke_width(2)),
                Circle::new(*b, 5, color.filled()),
            ])?;
        }
    }
    Ok(())
}

/// At most [`SERIES_POINTS`] points of a path, by stride (keeps the end).
fn decimate_path(p: &[(f64, f64)]) -> Vec<(f64, f64)> {
    let stride = p.len().div_ceil(SERIES_POINTS).max(1);
    let mut v: Vec<(f64, f64)> = p
        .iter()
        .step_by(stride)
        .filter(|q| q.0.is_finite() && q.1.is_finite())
        .copied()
        .collect();
    if let Some(last) = p.last().filter(|q| q.0.is_finite() && q.1.is_finite()) {
        if v.last() != Some(last) {
            v.push(*last);
        }
    }
    v
}

fn position_plot(
    root: &Canvas<'_>,
    scenario: &Scenario,
    flights: &[Flight],
    first: &Flight,
) -> DrawResult {
    let area = frame(
        root,
        &format!("{}: position and attitude", scenario.name),
        &legend(flights, true, false),
    )?;
    let t_end = end_time(flights);
    let panels = area.split_evenly((3, 2));
    let deg = 180.0 / std::f64::consts::PI;
    let axis = |i: usize, caption: &str, y_desc: &'static str| Panel {
        caption: caption.to_string(),
        y_desc,
        curves: flights
            .iter()
            .map(|f| controller_curve(f, series(&f.records, |r| r.x[idx::X + i])))
            .chain([Curve {
                points: series(&first.records, |r| r.reference.position[i]),
                color: REFERENCE,
                width: 2,
                dashed: true,
            }])
            .collect(),
        lines: vec![],
        min_span: 2e-3,
        include: vec![],
    };
    // the feed-forward attitude (controller state reference) is the
    // attitude reference
    let angle = |plant: usize, sref: usize, caption: &str, y_desc: &'static str| Panel {
        caption: caption.to_string(),
        y_desc,
        curves: flights
            .iter()
            .map(|f| controller_curve(f, series(&f.records, |r| r.x[plant] * deg)))
            .chain([Curve {
                points: series(&first.records, |r| r.sigma_ref[sref] * deg),
                color: REFERENCE,
                width: 2,
                dashed: true,
            }])
            .collect(),
        lines: vec![],
        min_span: 0.5,
        include: vec![],
    };
    let error = Panel {
        caption: "position error |x - x_ref| (dashed: settling tolerance)".into(),
        y_desc: "error (mm)",
        curves: flights
            .iter()
            .map(|f| {
                controller_curve(
                    f,
                    series(&f.records, |r| {
                        let e = r.error();
                        1e3 * (e[0] * e[0] + e[1] * e[1] + e[2] * e[2]).sqrt()
                    }),
                )
            })
            .collect(),
        lines: vec![1e3 * scenario.settle.tolerance],
        min_span: 1.0,
        include: vec![0.0],
    };
    let list = [
        axis(0, "X (world)", "X (m)"),
        axis(1, "Y (world)", "Y (m)"),
        axis(2, "Z (world, up)", "Z (m)"),
        error,
        angle(idx::PHI, 6, "roll", "roll (deg)"),
        angle(idx::THETA, 7, "pitch", "pitch (deg)"),
    ];
    for (a, p) in panels.iter().zip(&list) {
        draw_panel(a, t_end, p)?;
    }
    Ok(())
}

/// Limit rows on one input only: `(input, bound)`.
fn box_bounds(limits: &Limits) -> Vec<(usize, f64)> {
    limits
        .g
        .iter()
        .zip(&limits.h)
        .filter_map(|(g, h)| {
            let nz: Vec<usize> = (0..NU).filter(|&j| g[j] != 0.0).collect();
            match nz.as_slice() {
                // `+ 0.0` turns -0 into 0
                [j] => Some((*j, h / g[*j] + 0.0)),
                _ => None,
            }
        })
        .filter(|(_, b)| b.is_finite())
        .collect()
}

/// Smallest slack `h - g u` of the rows coupling several inputs (of all
/// rows if none couples); `None` without rows.
fn coupled_slack(limits: &Limits, u: &[f64; NU]) -> Option<f64> {
    let coupled = |g: &[f64; NU]| g.iter().filter(|c| **c != 0.0).count() > 1;
    let any = limits.g.iter().any(coupled);
    limits
        .g
        .iter()
        .zip(&limits.h)
        .filter(|(g, _)| !any || coupled(g))
        .map(|(g, h)| h - g.iter().zip(u).map(|(a, b)| a * b).sum::<f64>())
        .reduce(f64::min)
}

fn inputs_plot(
    root: &Canvas<'_>,
    scenario: &Scenario,
    flights: &[Flight],
    limits: &Limits,
    input_names: &[String],
) -> DrawResult {
    let area = frame(
        root,
        &format!("{}: inputs sent", scenario.name),
        &legend(flights, false, !limits.g.is_empty()),
    )?;
    let t_end = end_time(flights);
    let panels = area.split_evenly((2, 2));
    let bounds = box_bounds(limits);
    let name = |i: usize| {
        input_names
            .get(i)
            .cloned()
            .unwrap_or_else(|| format!("u{}", i + 1))
    };
    let y_descs: Vec<String> = (0..NU).map(|i| format!("{} (V)", name(i))).collect();
    let mut list: Vec<Panel<'_>> = (0..NU)
        .map(|i| {
            let curves: Vec<Curve> = flights
                .iter()
                .map(|f| controller_curve(f, series(&f.records, |r| r.u[i])))
                .collect();
            let mine: Vec<f64> = bounds
                .iter()
                .filter(|(j, _)| *j == i)
                .map(|(_, b)| *b)
                .collect();
            // show a bound when it is near the data: far ones would squash
            // the signal and are named in the caption instead
            let (lo, hi) = padded_range(
                curves.iter().flat_map(|c| c.points.iter().map(|p| p.1)),
                1.0,
            );
            let reach = (hi - lo).max(20.0);
            let include = mine
                .iter()
                .copied()
                .filter(|b| *b > lo - reach && *b < hi + reach)
                .collect();
            let caption = if mine.is_empty() {
                name(i)
            } else {
                let list: Vec<String> = mine.iter().map(|b| format!("{b}")).collect();
                format!("{} (box limits at {} V)", name(i), list.join(", "))
            };
            Panel {
                caption,
                y_desc: &y_descs[i],
                curves,
                lines: mine,
                min_span: 1.0,
                include,
            }
        })
        .collect();
    let coupled_caption = if limits.g.is_empty() {
        "no input limits".to_string()
    } else {
        "slack of the coupled limits: min over rows of h - g u (0 = on a limit)".to_string()
    };
    list.push(Panel {
        caption: coupled_caption,
        y_desc: "slack (V)",
        curves: flights
            .iter()
            .map(|f| {
                controller_curve(
                    f,
                    series(&f.records, |r| {
                        coupled_slack(limits, &r.u).unwrap_or(f64::NAN)
                    }),
                )
            })
            .collect(),
        lines: if limits.g.is_empty() {
            vec![]
        } else {
            vec![0.0]
        },
        min_span: 1.0,
        include: vec![0.0],
    });
    for (a, p) in panels.iter().zip(&list) {
        draw_panel(a, t_end, p)?;
    }
    Ok(())
}

#[cfg(test)]
pub(crate) mod tests;
