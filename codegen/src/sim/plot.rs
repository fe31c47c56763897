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
use ab_glyph::{point, Font, FontRef, PxScale, ScaleFont};
use plotters::coord::Shift;
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, VPos};
use plotters_backend::{BackendColor, BackendCoord, BackendTextStyle, DrawingErrorKind};
use std::error::Error;
use std::path::{Path, PathBuf};
use std::sync::OnceLock;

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

/// The embedded font, parsed once per process (and registered with
/// plotters, whose font descriptions look it up by family name).
fn font() -> Result<&'static FontRef<'static>, String> {
    static FONT_REF: OnceLock<Result<FontRef<'static>, String>> = OnceLock::new();
    FONT_REF
        .get_or_init(|| {
            plotters::style::register_font(FONT, FontStyle::Normal, ttf_noto_sans::REGULAR)
                .map_err(|_| "the embedded Noto Sans font does not parse".to_string())?;
            FontRef::try_from_slice(ttf_noto_sans::REGULAR).map_err(|e| e.to_string())
        })
        .as_ref()
        .map_err(Clone::clone)
}

type BackendError = DrawingErrorKind<<BitMapBackend<'static> as DrawingBackend>::ErrorType>;

/// The bitmap backend with its own text layout: plotters' `ab_glyph` text
/// drops each glyph's left side bearing, so letters collide ("cl" reads
/// "d"); this lays glyphs out with ab_glyph's bounds. Everything else is
/// the bitmap backend's.
pub struct Backend<'a> {
    inner: BitMapBackend<'a>,
}

/// Glyph pixels `(x, y, coverage)` and the line box's `(width, height)`.
type Layout = (Vec<(i32, i32, f32)>, (i32, i32));

/// Glyph pixels of `text` at `size` px: `(x, y, coverage)` relative to the
/// top left of the line box, and the box's size.
fn layout(text: &str, size: f64) -> Result<Layout, BackendError> {
    let font = font().map_err(|e| DrawingErrorKind::FontError(e.into()))?;
    let scale = PxScale::from(size as f32);
    let sf = font.as_scaled(scale);
    let mut caret = 0.0f32;
    let mut prev = None;
    let mut pixels = Vec::new();
    for c in text.chars() {
        let id = sf.glyph_id(c);
        if let Some(p) = prev {
            caret += sf.kern(p, id);
        }
        prev = Some(id);
        let glyph = id.with_scale_and_position(scale, point(caret, sf.ascent()));
        caret += sf.h_advance(id);
        if let Some(outline) = font.outline_glyph(glyph) {
            let b = outline.px_bounds();
            let (x0, y0) = (b.min.x as i32, b.min.y as i32);
            outline.draw(|x, y, cov| {
                if cov > 1.0 / 255.0 {
                    pixels.push((x0 + x as i32, y0 + y as i32, cov.min(1.0)));
                }
            });
        }
    }
    let height = (sf.ascent() - sf.descent()).ceil() as i32;
    Ok((pixels, (caret.ceil() as i32, height)))
}

impl DrawingBackend for Backend<'_> {
    type ErrorType = <BitMapBackend<'static> as DrawingBackend>::ErrorType;

    fn get_size(&self) -> (u32, u32) {
        self.inner.get_size()
    }
    fn ensure_prepared(&mut self) -> Result<(), BackendError> {
        self.inner.ensure_prepared()
    }
    fn present(&mut self) -> Result<(), BackendError> {
        self.inner.present()
    }
    fn draw_pixel(&mut self, p: BackendCoord, c: BackendColor) -> Result<(), BackendError> {
        self.inner.draw_pixel(p, c)
    }
    fn draw_line<S: plotters_backend::BackendStyle>(
        &mut self,
        from: BackendCoord,
        to: BackendCoord,
        style: &S,
    ) -> Result<(), BackendError> {
        self.inner.draw_line(from, to, style)
    }
    fn draw_rect<S: plotters_backend::BackendStyle>(
        &mut self,
        a: BackendCoord,
        b: BackendCoord,
        style: &S,
        fill: bool,
    ) -> Result<(), BackendError> {
        self.inner.draw_rect(a, b, style, fill)
    }
    fn draw_path<S: plotters_backend::BackendStyle, I: IntoIterator<Item = BackendCoord>>(
        &mut self,
        path: I,
        style: &S,
    ) -> Result<(), BackendError> {
        self.inner.draw_path(path, style)
    }
    fn draw_circle<S: plotters_backend::BackendStyle>(
        &mut self,
        center: BackendCoord,
        radius: u32,
        style: &S,
        fill: bool,
    ) -> Result<(), BackendError> {
        self.inner.draw_circle(center, radius, style, fill)
    }
    fn fill_polygon<S: plotters_backend::BackendStyle, I: IntoIterator<Item = BackendCoord>>(
        &mut self,
        vert: I,
        style: &S,
    ) -> Result<(), BackendError> {
        self.inner.fill_polygon(vert, style)
    }
    fn blit_bitmap(
        &mut self,
        pos: BackendCoord,
        size: (u32, u32),
        src: &[u8],
    ) -> Result<(), BackendError> {
        self.inner.blit_bitmap(pos, size, src)
    }

    fn draw_text<T: BackendTextStyle>(
        &mut self,
        text: &str,
        style: &T,
        pos: BackendCoord,
    ) -> Result<(), BackendError> {
        let color = style.color();
        if color.alpha == 0.0 {
            return Ok(());
        }
        let (pixels, (w, h)) = layout(text, style.size())?;
        let anchor = style.anchor();
        let dx = match anchor.h_pos {
            HPos::Left => 0,
            HPos::Center => -w / 2,
            HPos::Right => -w,
        };
        let dy = match anchor.v_pos {
            VPos::Top => 0,
            VPos::Center => -h / 2,
            VPos::Bottom => -h,
        };
        let trans = style.transform();
        let (width, height) = self.get_size();
        for (x, y, cov) in pixels {
            let (x, y) = trans.transform(x + dx, y + dy);
            let (x, y) = (pos.0 + x, pos.1 + y);
            if x >= 0 && y >= 0 && (x as u32) < width && (y as u32) < height {
                let c = BackendColor {
                    alpha: color.alpha * f64::from(cov),
                    rgb: color.rgb,
                };
                self.inner.draw_pixel((x, y), c)?;
            }
        }
        Ok(())
    }

    fn estimate_text_size<T: BackendTextStyle>(
        &self,
        text: &str,
        style: &T,
    ) -> Result<(u32, u32), BackendError> {
        let (_, (w, h)) = layout(text, style.size())?;
        Ok((w.max(0) as u32, h.max(0) as u32))
    }
}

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
pub(crate) mod tests {
    use super::*;
    use crate::sim::flight::Metrics;
    use crate::sim::reference::SetPoint;
    use gainsched_runtime::Status;

    /// A circle scenario (parsed from TOML, as users write them).
    pub(crate) fn scenario(name: &str) -> Scenario {
        let text = format!(
            "name = \"{name}\"\ndescription = \"a <small> circle & more\"\nduration = 1.0\n\
             [reference]\nkind = \"circle\"\nradius = 0.05\nspeed = 0.2\ncenter = [0.0, 0.0, 0.0]\nramp = 0.0\n"
        );
        Scenario::parse(Path::new("s.toml"), &text).unwrap()
    }

    pub(crate) fn metrics() -> Metrics {
        Metrics {
            rms_position: 1e-3,
            max_position: 2e-3,
            rms_xy: 1e-3,
            max_tilt_deg: 5.0,
            limit_active_share: 0.0,
            violations_before_projection: 0,
            max_violation_before_projection: 0.0,
            violations_sent: 0,
            fallbacks: 0,
            clamped_share: 0.0,
            settled: true,
            settling_time: Some(0.5),
            final_error: 1e-4,
            peak_acceleration_g: 0.3,
            mean_iterations: 0.0,
        }
    }

    /// A synthetic flight around a 5 cm circle, lagging by `lag` s.
    pub(crate) fn flight(kind: ControllerKind, lag: f64, n: usize) -> Flight {
        let records = (0..n)
            .map(|k| {
                let t = k as f64 * 1e-3;
                let w = 4.0;
                let circle = |t: f64| [0.05 * (w * t).cos(), 0.05 * (w * t).sin(), 0.0];
                let mut x = [0.0; 12];
                let p = circle(t - lag);
                x[..3].copy_from_slice(&p);
                x[idx::PHI] = 0.05 * (w * t).sin();
                x[idx::THETA] = -0.05 * (w * t).cos();
                let a = 130.0 + 5.0 * (w * t).sin();
                let da = 20.0 * (3.0 * w * t).sin();
                let vo = 110.0 * (w * t).cos();
                Record {
                    t,
                    x,
                    reference: SetPoint {
                        position: circle(t),
                        velocity: [0.0; 3],
                        acceleration: [0.0; 3],
                    },
                    sigma: [0.0; 10],
                    sigma_ref: [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.04, -0.04, 0.0, 0.0],
                    u: [a, da, vo],
                    raw: [a, da, vo],
                    status: Status::EMPTY,
                    iterations: 0,
                    force: [0.0; 3],
                }
            })
            .collect();
        Flight {
            controller: kind,
            rate_hz: 1000.0,
            records,
            metrics: metrics(),
        }
    }

    /// RoboFly's limits: `0 <= A <= 250`, `A +- dA +- Vo <= 250`.
    pub(crate) fn limits() -> Limits {
        let mut g = vec![[1.0, 0.0, 0.0], [-1.0, 0.0, 0.0]];
        let mut h = vec![250.0, 0.0];
        for s1 in [1.0, -1.0] {
            for s2 in [1.0, -1.0] {
                g.push([1.0, s1, s2]);
                h.push(250.0);
            }
        }
        Limits { g, h }
    }

    fn names() -> Vec<String> {
        ["A", "dA", "Vo"].map(String::from).to_vec()
    }

    fn temp_dir(tag: &str) -> PathBuf {
        let d = std::env::temp_dir().join(format!("gainsched-plot-{tag}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        d
    }

    /// Decodes a PNG: `(width, height, RGB bytes)`.
    pub(crate) fn decode(bytes: &[u8]) -> (u32, u32, Vec<u8>) {
        let mut reader = png::Decoder::new(std::io::Cursor::new(bytes))
            .read_info()
            .unwrap();
        let mut buf = vec![0; reader.output_buffer_size().unwrap()];
        let info = reader.next_frame(&mut buf).unwrap();
        assert_eq!(info.color_type, png::ColorType::Rgb);
        buf.truncate(info.buffer_size());
        (info.width, info.height, buf)
    }

    fn flights() -> Vec<Flight> {
        vec![
            flight(ControllerKind::HoverLqr, 0.05, 1000),
            flight(ControllerKind::MpcAdmm, 0.01, 1000),
        ]
    }

    #[test]
    fn writes_three_decodable_pngs_with_the_controllers_colours() {
        let dir = temp_dir("ok");
        let paths = write_plots(&dir, &scenario("loop"), &flights(), &limits(), &names()).unwrap();
        let files: Vec<String> = paths
            .iter()
            .map(|p| p.file_name().unwrap().to_string_lossy().into_owned())
            .collect();
        assert_eq!(
            files,
            ["loop-xy.png", "loop-position.png", "loop-inputs.png"]
        );
        for p in &paths {
            let bytes = std::fs::read(p).unwrap();
            assert_eq!(&bytes[..8], b"\x89PNG\r\n\x1a\n", "{}", p.display());
            let (w, h, rgb) = decode(&bytes);
            assert_eq!((w, h), (WIDTH, HEIGHT));
            // both controllers' colours are drawn, and text (dark pixels)
            let has = |c: RGBColor| rgb.chunks(3).any(|px| px == [c.0, c.1, c.2]);
            assert!(
                has(controller_color(ControllerKind::HoverLqr)),
                "{}",
                p.display()
            );
            assert!(
                has(controller_color(ControllerKind::MpcAdmm)),
                "{}",
                p.display()
            );
            assert!(
                !has(controller_color(ControllerKind::MpcClarabel)),
                "{}",
                p.display()
            );
            let dark = rgb
                .chunks(3)
                .filter(|px| px.iter().all(|v| *v < 60))
                .count();
            assert!(dark > 2000, "{}: {dark} dark pixels: no text?", p.display());
        }
        // no temporary files are left behind
        let left: Vec<_> = std::fs::read_dir(&dir).unwrap().collect();
        assert_eq!(left.len(), 3);
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn output_is_deterministic() {
        let s = scenario("det");
        let a = render_plots(&s, &flights(), &limits(), &names()).unwrap();
        let b = render_plots(&s, &flights(), &limits(), &names()).unwrap();
        assert_eq!(a, b);
        // and depends on the data
        let mut other = flights();
        other[0].records[500].u[0] = 250.0;
        let c = render_plots(&s, &other, &limits(), &names()).unwrap();
        assert_eq!(a[0], c[0]);
        assert_ne!(a[2], c[2]);
    }

    #[test]
    fn an_unwritable_directory_is_a_clean_error_naming_the_path() {
        let dir = temp_dir("bad");
        std::fs::create_dir_all(&dir).unwrap();
        let file = dir.join("plain-file");
        std::fs::write(&file, b"x").unwrap();
        let target = file.join("plots");
        let e = write_plots(&target, &scenario("w"), &flights(), &limits(), &names()).unwrap_err();
        let msg = e.to_string();
        assert!(matches!(e, PlotError::Write { .. }), "{msg}");
        assert!(msg.contains(&target.display().to_string()), "{msg}");
        assert!(!msg.contains('\n'), "{msg}");
        // a directory in place of the file itself
        let e = write_atomic(&dir, b"x").unwrap_err();
        assert!(e.to_string().contains("cannot write"), "{e}");
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn no_records_is_an_error_and_non_finite_values_are_skipped() {
        let mut empty = flight(ControllerKind::HoverLqr, 0.0, 0);
        empty.records.clear();
        let e = render_plots(&scenario("e"), &[empty], &limits(), &names()).unwrap_err();
        assert!(
            e.to_string().starts_with("e-xy.png: nothing to plot"),
            "{e}"
        );
        let mut f = flight(ControllerKind::ScheduledLqr, 0.0, 200);
        f.records[10].x[0] = f64::NAN;
        f.records[11].u[1] = f64::INFINITY;
        let none = Limits {
            g: vec![],
            h: vec![],
        };
        let out = render_plots(&scenario("n"), &[f], &none, &[]).unwrap();
        assert_eq!(out.len(), 3);
    }

    #[test]
    fn decimation_keeps_extremes_and_ranges_are_padded() {
        let mut p: Vec<(f64, f64)> = (0..10_000).map(|i| (i as f64, 0.0)).collect();
        p[4321].1 = 7.0;
        p[777].1 = -3.0;
        let d = decimate(&p, 100);
        assert!(d.len() <= 102, "{}", d.len());
        assert!(d.contains(&(4321.0, 7.0)) && d.contains(&(777.0, -3.0)));
        assert!(d.windows(2).all(|w| w[0].0 <= w[1].0));
        let (lo, hi) = padded_range([1.0, 1.0, f64::NAN], 2.0);
        assert!((lo - (1.0 - 1.05)).abs() < 1e-12 && (hi - 2.05).abs() < 1e-12);
        assert_eq!(padded_range([f64::NAN], 1.0), (-1.0, 1.0));
        assert_eq!(coupled_slack(&limits(), &[130.0, 10.0, 100.0]), Some(10.0));
        assert_eq!(box_bounds(&limits()), vec![(0, 250.0), (0, -0.0)]);
    }
}
