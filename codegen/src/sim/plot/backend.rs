//! The bitmap backend with its own text layout, and the embedded font.

use super::FONT;
use ab_glyph::{point, Font, FontRef, PxScale, ScaleFont};
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, VPos};
use plotters_backend::{BackendColor, BackendCoord, BackendTextStyle, DrawingErrorKind};
use std::sync::OnceLock;

/// The embedded font, parsed once per process (and registered with
/// plotters, whose font descriptions look it up by family name).
pub(super) fn font() -> Result<&'static FontRef<'static>, String> {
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
    pub(super) inner: BitMapBackend<'a>,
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
