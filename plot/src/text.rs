//! The embedded font and the drawing backend wrapper that renders text with it.
//!
//! Plotters' `ab_glyph` text path drops each glyph's left side bearing and puts the baseline
//! half an em below the anchor, so PNG labels come out with uneven letter spacing and poke out
//! of their layout box. [`Canvas`] wraps a backend and takes over text: in PNG it rasterises
//! the glyphs itself (kerning, bearings, baseline from the font's ascent), and in SVG it keeps
//! plotters' `<text>` elements but names a font list (`DejaVu Sans, Verdana, sans-serif`) and a
//! size that match the metrics the layout was computed with. Both backends measure text with
//! the same function, so legends and label areas fit the text drawn into them.

use std::sync::OnceLock;

use ab_glyph::{Font, FontRef, PxScale, ScaleFont, point};
use plotters::style::FontStyle;
use plotters_backend::text_anchor::{HPos, Pos, VPos};
use plotters_backend::{
    BackendColor, BackendCoord, BackendStyle, BackendTextStyle, DrawingBackend, DrawingErrorKind, FontFamily,
    FontTransform,
};

/// DejaVu Sans 2.37 (Bitstream Vera licence, see `assets/LICENSE-DejaVu.txt`).
static DEJAVU_SANS: &[u8] = include_bytes!("../assets/DejaVuSans.ttf");

/// The family name every text style in this crate uses; the embedded font is registered
/// with plotters under it.
pub(crate) const FAMILY: &str = "sans-serif";

/// The font list written into SVG `font-family`: the embedded face first, then a face with
/// close metrics, then the viewer's default sans-serif.
const SVG_FAMILY: &str = "DejaVu Sans, Verdana, sans-serif";

/// The parsed embedded font, or `None` if it failed to parse (it never does; a test checks).
fn font() -> Option<&'static FontRef<'static>> {
    static FONT: OnceLock<Option<FontRef<'static>>> = OnceLock::new();
    FONT.get_or_init(|| FontRef::try_from_slice(DEJAVU_SANS).ok()).as_ref()
}

/// Registers the embedded font with plotters (once) and reports whether it is usable.
pub(crate) fn ensure_font() -> bool {
    static REGISTERED: OnceLock<bool> = OnceLock::new();
    *REGISTERED.get_or_init(|| {
        font().is_some() && plotters::style::register_font(FAMILY, FontStyle::Normal, DEJAVU_SANS).is_ok()
    })
}

/// One glyph placed on the text's baseline, `x` from the start of the text.
struct PlacedGlyph {
    id: ab_glyph::GlyphId,
    x: f32,
}

/// Text laid out at one size: glyph positions, advance width, ascent and descent in pixels.
struct Layout {
    glyphs: Vec<PlacedGlyph>,
    width: f32,
    ascent: f32,
    descent: f32,
}

fn layout(font: &FontRef<'static>, size: f64, text: &str) -> Layout {
    let scaled = font.as_scaled(PxScale::from(size.max(0.0) as f32));
    let mut glyphs = Vec::with_capacity(text.len());
    let mut x = 0.0f32;
    let mut prev = None;
    for c in text.chars().filter(|c| !c.is_control()) {
        let id = scaled.glyph_id(c);
        if let Some(prev) = prev {
            x += scaled.kern(prev, id);
        }
        glyphs.push(PlacedGlyph { id, x });
        x += scaled.h_advance(id);
        prev = Some(id);
    }
    Layout { glyphs, width: x, ascent: scaled.ascent(), descent: scaled.descent() }
}

/// Width and height in pixels of `text` at `size` (the size plotters' text styles carry).
pub(crate) fn measure(size: f64, text: &str) -> (u32, u32) {
    match font() {
        Some(font) => {
            let l = layout(font, size, text);
            (l.width.ceil().max(0.0) as u32, (l.ascent - l.descent).ceil().max(0.0) as u32)
        }
        None => ((size * 0.6 * text.chars().count() as f64) as u32, size as u32),
    }
}

/// A backend wrapper whose text is drawn (PNG) or described (SVG) with the embedded font.
pub(crate) struct Canvas<B> {
    inner: B,
    raster_text: bool,
}

impl<B: DrawingBackend> Canvas<B> {
    /// Wraps a pixel backend: text is rasterised from the embedded font.
    pub(crate) fn raster(inner: B) -> Self {
        Self { inner, raster_text: true }
    }

    /// Wraps a vector backend: text stays text, with a font list and size matching the layout.
    pub(crate) fn vector(inner: B) -> Self {
        Self { inner, raster_text: false }
    }

    fn rasterise<S: BackendTextStyle>(
        &mut self,
        text: &str,
        style: &S,
        pos: BackendCoord,
    ) -> Result<(), DrawingErrorKind<B::ErrorType>> {
        let color = style.color();
        let Some(font) = font() else { return Ok(()) };
        if color.alpha == 0.0 || text.is_empty() {
            return Ok(());
        }
        let size = style.size();
        let l = layout(font, size, text);
        let height = l.ascent - l.descent;
        let Pos { h_pos, v_pos } = style.anchor();
        let dx = match h_pos {
            HPos::Left => 0.0,
            HPos::Center => -l.width / 2.0,
            HPos::Right => -l.width,
        };
        let top = match v_pos {
            VPos::Top => 0.0,
            VPos::Center => -height / 2.0,
            VPos::Bottom => -height,
        };
        let baseline = top + l.ascent;
        let transform = style.transform();
        let (w, h) = self.inner.get_size();
        let scale = PxScale::from(size as f32);
        let mut result = Ok(());
        for g in &l.glyphs {
            let glyph = g.id.with_scale_and_position(scale, point(dx + g.x, baseline));
            let Some(outline) = font.outline_glyph(glyph) else { continue };
            let bounds = outline.px_bounds();
            let (bx, by) = (bounds.min.x as i32, bounds.min.y as i32);
            let inner = &mut self.inner;
            outline.draw(|gx, gy, coverage| {
                if result.is_err() || coverage <= 0.0 {
                    return;
                }
                let (tx, ty) = transform.transform(bx + gx as i32, by + gy as i32);
                let (x, y) = (pos.0 + tx, pos.1 + ty);
                if x < 0 || y < 0 || x >= w as i32 || y >= h as i32 {
                    return;
                }
                let alpha = color.alpha * f64::from(coverage.min(1.0));
                result = inner.draw_pixel((x, y), BackendColor { alpha, rgb: color.rgb });
            });
            if result.is_err() {
                break;
            }
        }
        result
    }
}

/// A text style as the SVG backend should write it: the font list and a font size that gives
/// the same em as the raster text (plotters writes `size / 1.24` as the SVG font size, while
/// the raster text uses `size` as ascent-to-descent height).
struct SvgTextStyle<'a, S> {
    inner: &'a S,
    size: f64,
}

impl<S: BackendTextStyle> BackendTextStyle for SvgTextStyle<'_, S> {
    type FontError = S::FontError;

    fn color(&self) -> BackendColor {
        self.inner.color()
    }

    fn size(&self) -> f64 {
        self.size
    }

    fn transform(&self) -> FontTransform {
        self.inner.transform()
    }

    fn style(&self) -> FontStyle {
        self.inner.style()
    }

    fn anchor(&self) -> Pos {
        self.inner.anchor()
    }

    fn family(&self) -> FontFamily<'_> {
        FontFamily::Name(SVG_FAMILY)
    }

    fn layout_box(&self, text: &str) -> Result<((i32, i32), (i32, i32)), Self::FontError> {
        self.inner.layout_box(text)
    }

    fn draw<E, DrawFunc: FnMut(i32, i32, BackendColor) -> Result<(), E>>(
        &self,
        text: &str,
        pos: BackendCoord,
        draw: DrawFunc,
    ) -> Result<Result<(), E>, Self::FontError> {
        self.inner.draw(text, pos, draw)
    }
}

/// Ratio of the em to the ascent-to-descent height of the embedded font.
fn em_per_height() -> f64 {
    match font() {
        Some(font) => {
            let units_per_em = f64::from(font.units_per_em().unwrap_or(2048.0));
            let height = f64::from(font.height_unscaled());
            if height > 0.0 { units_per_em / height } else { 1.0 }
        }
        None => 1.0,
    }
}

impl<B: DrawingBackend> DrawingBackend for Canvas<B> {
    type ErrorType = B::ErrorType;

    fn get_size(&self) -> (u32, u32) {
        self.inner.get_size()
    }

    fn ensure_prepared(&mut self) -> Result<(), DrawingErrorKind<Self::ErrorType>> {
        self.inner.ensure_prepared()
    }

    fn present(&mut self) -> Result<(), DrawingErrorKind<Self::ErrorType>> {
        self.inner.present()
    }

    fn draw_pixel(
        &mut self,
        point: BackendCoord,
        color: BackendColor,
    ) -> Result<(), DrawingErrorKind<Self::ErrorType>> {
        self.inner.draw_pixel(point, color)
    }

    fn draw_line<S: BackendStyle>(
        &mut self,
        from: BackendCoord,
        to: BackendCoord,
        style: &S,
    ) -> Result<(), DrawingErrorKind<Self::ErrorType>> {
        self.inner.draw_line(from, to, style)
    }

    fn draw_rect<S: BackendStyle>(
        &mut self,
        upper_left: BackendCoord,
        bottom_right: BackendCoord,
        style: &S,
        fill: bool,
    ) -> Result<(), DrawingErrorKind<Self::ErrorType>> {
        self.inner.draw_rect(upper_left, bottom_right, style, fill)
    }

    fn draw_path<S: BackendStyle, I: IntoIterator<Item = BackendCoord>>(
        &mut self,
        path: I,
        style: &S,
    ) -> Result<(), DrawingErrorKind<Self::ErrorType>> {
        self.inner.draw_path(path, style)
    }

    fn draw_circle<S: BackendStyle>(
        &mut self,
        center: BackendCoord,
        radius: u32,
        style: &S,
        fill: bool,
    ) -> Result<(), DrawingErrorKind<Self::ErrorType>> {
        self.inner.draw_circle(center, radius, style, fill)
    }

    fn fill_polygon<S: BackendStyle, I: IntoIterator<Item = BackendCoord>>(
        &mut self,
        vert: I,
        style: &S,
    ) -> Result<(), DrawingErrorKind<Self::ErrorType>> {
        self.inner.fill_polygon(vert, style)
    }

    fn draw_text<S: BackendTextStyle>(
        &mut self,
        text: &str,
        style: &S,
        pos: BackendCoord,
    ) -> Result<(), DrawingErrorKind<Self::ErrorType>> {
        if self.raster_text {
            self.rasterise(text, style, pos)
        } else {
            // plotters-svg writes `font-size = size / 1.24`; pick `size` so that equals the em
            // of the raster text, `style.size() * em_per_height()`.
            let size = style.size() * em_per_height() * 1.24;
            self.inner.draw_text(text, &SvgTextStyle { inner: style, size }, pos)
        }
    }

    fn estimate_text_size<S: BackendTextStyle>(
        &self,
        text: &str,
        style: &S,
    ) -> Result<(u32, u32), DrawingErrorKind<Self::ErrorType>> {
        Ok(measure(style.size(), text))
    }

    fn blit_bitmap(
        &mut self,
        pos: BackendCoord,
        size: (u32, u32),
        src: &[u8],
    ) -> Result<(), DrawingErrorKind<Self::ErrorType>> {
        self.inner.blit_bitmap(pos, size, src)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn embedded_font_parses_and_registers() {
        assert!(font().is_some());
        assert!(ensure_font());
    }

    #[test]
    fn embedded_font_has_the_glyphs_plots_use() {
        let font = font().expect("font parses");
        for c in "µΓγμτΔ²³∫≤≥−·×%–—⁰¹²³⁴⁵⁶⁷⁸⁹⁻".chars() {
            assert_ne!(font.glyph_id(c).0, 0, "missing glyph for {c:?}");
        }
    }

    #[test]
    fn measure_grows_with_text_and_size() {
        let (w1, h1) = measure(16.0, "time");
        let (w2, _) = measure(16.0, "time t [s]");
        let (w3, h3) = measure(32.0, "time");
        assert!(w1 > 0 && w2 > w1 && w3 > w1);
        assert!(h3 > h1 && h1 > 0);
        assert_eq!(measure(16.0, ""), (0, measure(16.0, "").1));
    }
}
