//! The look shared by every figure: palette, font sizes, frame, legend, and drawing helpers.

use plotters::backend::DrawingBackend;
use plotters::chart::{ChartBuilder, ChartContext, SeriesLabelPosition};
use plotters::coord::Shift;
use plotters::coord::cartesian::Cartesian2d;
use plotters::drawing::{DrawingArea, DrawingAreaErrorKind};
use plotters::element::{DashedPathElement, PathElement, Rectangle, Text};
use plotters::style::text_anchor::{HPos, Pos, VPos};
use plotters::style::{Color, IntoFont, RGBColor, ShapeStyle, TextStyle, WHITE};

use crate::axis::{Axis, AxisCoord, clip_polyline};
use crate::text::{FAMILY, measure};

/// Okabe–Ito colours, distinguishable with the common colour-vision deficiencies; yellow last
/// because it is faint on white.
pub(crate) const PALETTE: [RGBColor; 8] = [
    RGBColor(0, 114, 178),   // blue
    RGBColor(213, 94, 0),    // vermillion
    RGBColor(0, 158, 115),   // bluish green
    RGBColor(204, 121, 167), // reddish purple
    RGBColor(230, 159, 0),   // orange
    RGBColor(86, 180, 233),  // sky blue
    RGBColor(0, 0, 0),       // black
    RGBColor(240, 228, 66),  // yellow
];

/// The `i`-th series colour, cycling through [`PALETTE`].
pub(crate) fn color(i: usize) -> RGBColor {
    PALETTE[i % PALETTE.len()]
}

/// Dark grey for reference lines and annotations.
pub(crate) const INK: RGBColor = RGBColor(40, 40, 40);

/// Text sizes in pixels from ascent to descent (plotters' font size): title, axis
/// descriptions, tick labels, legend entries.
pub(crate) const TITLE_SIZE: f64 = 28.0;
pub(crate) const DESC_SIZE: f64 = 20.0;
pub(crate) const TICK_SIZE: f64 = 16.0;
pub(crate) const LEGEND_SIZE: f64 = 16.0;

/// Line width of data curves, in pixels.
pub(crate) const LINE_WIDTH: u32 = 2;

/// The coordinate system of every chart: our own ticks on two f64 axes.
pub(crate) type Coord = Cartesian2d<AxisCoord, AxisCoord>;

/// A chart being drawn.
pub(crate) type Chart<'a, DB> = ChartContext<'a, DB, Coord>;

/// The error of a drawing step.
pub(crate) type DrawError<DB> = DrawingAreaErrorKind<<DB as DrawingBackend>::ErrorType>;

/// A text style of the embedded font.
pub(crate) fn font(size: f64) -> TextStyle<'static> {
    (FAMILY, size).into_font().into()
}

/// A text style of the embedded font, coloured and anchored.
pub(crate) fn font_at(size: f64, color: RGBColor, h: HPos, v: VPos) -> TextStyle<'static> {
    TextStyle { color: color.to_backend_color(), pos: Pos::new(h, v), ..font(size) }
}

/// What to write around the plotting area.
pub(crate) struct Frame<'a> {
    pub(crate) title: &'a str,
    pub(crate) x_desc: &'a str,
    pub(crate) y_desc: &'a str,
    /// Whether to draw horizontal grid lines at the y ticks.
    pub(crate) y_grid: bool,
}

/// Builds the chart: title, axes with our ticks and labels, grid.
pub(crate) fn build<'a, DB: DrawingBackend>(
    root: &'a DrawingArea<DB, Shift>,
    frame: &Frame<'_>,
    x: &Axis,
    y: &Axis,
) -> Result<Chart<'a, DB>, DrawError<DB>> {
    let tick_h = measure(TICK_SIZE, "0").1;
    let desc_h = measure(DESC_SIZE, "Ag").1;
    let y_tick_w = y.labels.iter().map(|l| measure(TICK_SIZE, l).0).max().unwrap_or(0);
    let y_area = y_tick_w + 14 + desc_h + 18;
    let x_area = tick_h + 14 + desc_h + 18;
    let last_x_label_half = x.labels.last().map_or(0, |l| measure(TICK_SIZE, l).0 / 2);
    let title = if frame.title.trim().is_empty() { " " } else { frame.title };
    let mut chart = ChartBuilder::on(root)
        .caption(title, font(TITLE_SIZE))
        .margin_top(12)
        .margin_left(16)
        .margin_bottom(10)
        .margin_right(24 + last_x_label_half.min(80))
        .x_label_area_size(x_area)
        .y_label_area_size(y_area)
        .build_cartesian_2d(x.coord(), y.coord())?;
    let x_label = |v: &f64| x.label(*v);
    let y_label = |v: &f64| y.label(*v);
    let mut mesh = chart.configure_mesh();
    if !frame.y_grid {
        mesh.disable_y_mesh();
    }
    mesh.bold_line_style(RGBColor(205, 205, 205).stroke_width(1))
        .light_line_style(RGBColor(236, 236, 236).stroke_width(1))
        .axis_style(INK.stroke_width(1))
        .x_label_formatter(&x_label)
        .y_label_formatter(&y_label)
        .x_label_style(font(TICK_SIZE))
        .y_label_style(font(TICK_SIZE))
        .x_desc(frame.x_desc)
        .y_desc(frame.y_desc)
        .axis_desc_style(font(DESC_SIZE))
        .set_all_tick_mark_size(6)
        .draw()?;
    Ok(chart)
}

/// What the legend must not cover, and what it will list.
///
/// Figures record every drawn curve, bar and marker here (in plot coordinates) and every
/// labelled series; [`draw_legend`] then puts the legend in the corner that hides least.
pub(crate) struct Legend {
    x: (f64, f64),
    y: (f64, f64),
    /// Occupied cells of a `COLS × ROWS` grid over the plotting area, row 0 at the bottom.
    cells: Vec<bool>,
    labels: Vec<String>,
}

const COLS: usize = 60;
const ROWS: usize = 36;

impl Legend {
    pub(crate) fn new(x: &Axis, y: &Axis) -> Self {
        Self { x: (x.lo, x.hi), y: (y.lo, y.hi), cells: vec![false; COLS * ROWS], labels: Vec::new() }
    }

    /// A point in plot coordinates as fractions of the plotting area.
    fn frac(&self, p: (f64, f64)) -> (f64, f64) {
        ((p.0 - self.x.0) / (self.x.1 - self.x.0), (p.1 - self.y.0) / (self.y.1 - self.y.0))
    }

    fn mark_frac(&mut self, (fx, fy): (f64, f64)) {
        if (0.0..=1.0).contains(&fx) && (0.0..=1.0).contains(&fy) {
            let c = ((fx * COLS as f64) as usize).min(COLS - 1);
            let r = ((fy * ROWS as f64) as usize).min(ROWS - 1);
            self.cells[r * COLS + c] = true;
        }
    }

    /// Records a series entry.
    pub(crate) fn add_label(&mut self, label: impl Into<String>) {
        self.labels.push(label.into());
    }

    /// Records a marker or a point of a curve.
    pub(crate) fn add_point(&mut self, p: (f64, f64)) {
        let f = self.frac(p);
        self.mark_frac(f);
    }

    /// Records a polyline, sampled finely enough to mark every cell it crosses.
    pub(crate) fn add_polyline(&mut self, points: &[(f64, f64)]) {
        if let [only] = points {
            self.add_point(*only);
        }
        for w in points.windows(2) {
            let (a, b) = (self.frac(w[0]), self.frac(w[1]));
            let cells = ((b.0 - a.0).abs() * COLS as f64).max((b.1 - a.1).abs() * ROWS as f64);
            let steps = if cells.is_finite() {
                (cells * 2.0).ceil().clamp(1.0, 4.0 * COLS as f64) as usize
            } else {
                1
            };
            for k in 0..=steps {
                let t = k as f64 / steps as f64;
                self.mark_frac((a.0 + t * (b.0 - a.0), a.1 + t * (b.1 - a.1)));
            }
        }
    }

    /// Records a filled rectangle between two corners.
    pub(crate) fn add_rect(&mut self, p0: (f64, f64), p1: (f64, f64)) {
        let (a, b) = (self.frac(p0), self.frac(p1));
        let (x0, x1) = (a.0.min(b.0).clamp(0.0, 1.0), a.0.max(b.0).clamp(0.0, 1.0));
        let (y0, y1) = (a.1.min(b.1).clamp(0.0, 1.0), a.1.max(b.1).clamp(0.0, 1.0));
        if !(x0 <= x1 && y0 <= y1) {
            return;
        }
        let (c0, c1) = ((x0 * COLS as f64) as usize, ((x1 * COLS as f64) as usize).min(COLS - 1));
        let (r0, r1) = ((y0 * ROWS as f64) as usize, ((y1 * ROWS as f64) as usize).min(ROWS - 1));
        for r in r0.min(ROWS - 1)..=r1 {
            for c in c0.min(COLS - 1)..=c1 {
                self.cells[r * COLS + c] = true;
            }
        }
    }

    /// Occupied cells inside the fractional box `[fx0, fx1] × [fy0, fy1]`.
    fn crowding(&self, fx0: f64, fx1: f64, fy0: f64, fy1: f64) -> usize {
        let c0 = (fx0.clamp(0.0, 1.0) * COLS as f64) as usize;
        let c1 = ((fx1.clamp(0.0, 1.0) * COLS as f64).ceil() as usize).min(COLS);
        let r0 = (fy0.clamp(0.0, 1.0) * ROWS as f64) as usize;
        let r1 = ((fy1.clamp(0.0, 1.0) * ROWS as f64).ceil() as usize).min(ROWS);
        (r0..r1).map(|r| (c0..c1).filter(|c| self.cells[r * COLS + c]).count()).sum()
    }
}

/// Draws the legend in the corner where it covers the fewest recorded marks (ties go to the
/// earlier corner in `preference`); nothing if no series was labelled.
pub(crate) fn draw_legend<'a, DB: DrawingBackend + 'a>(
    chart: &mut Chart<'a, DB>,
    legend: &Legend,
    preference: &[SeriesLabelPosition],
) -> Result<(), DrawError<DB>> {
    if legend.labels.is_empty() {
        return Ok(());
    }
    let (pw, ph) = chart.plotting_area().dim_in_pixel();
    let (pw, ph) = (f64::from(pw.max(1)), f64::from(ph.max(1)));
    let text_w = legend.labels.iter().map(|l| measure(LEGEND_SIZE, l).0).max().unwrap_or(0);
    let row_h = f64::from(measure(LEGEND_SIZE, "Ag").1) + 4.0;
    // Plotters' layout: margin, swatch area, text; rows of text height plus spacing.
    let box_w = (LEGEND_MARGIN + 34.0 + f64::from(text_w) + 20.0) / pw;
    let box_h = (LEGEND_MARGIN + row_h * legend.labels.len() as f64 + 12.0) / ph;
    let corners = [
        (SeriesLabelPosition::UpperRight, (1.0 - box_w, 1.0), (1.0 - box_h, 1.0)),
        (SeriesLabelPosition::UpperLeft, (0.0, box_w), (1.0 - box_h, 1.0)),
        (SeriesLabelPosition::LowerRight, (1.0 - box_w, 1.0), (0.0, box_h)),
        (SeriesLabelPosition::LowerLeft, (0.0, box_w), (0.0, box_h)),
    ];
    let rank = |p: &SeriesLabelPosition| preference.iter().position(|q| q == p).unwrap_or(usize::MAX);
    let best = corners
        .iter()
        .map(|(pos, (x0, x1), (y0, y1))| (legend.crowding(*x0, *x1, *y0, *y1), rank(pos), pos.clone()))
        .min_by_key(|(crowd, rank, _)| (*crowd, *rank))
        .map_or(SeriesLabelPosition::UpperRight, |(_, _, pos)| pos);
    chart
        .configure_series_labels()
        .position(best)
        .margin(LEGEND_MARGIN as u32)
        .legend_area_size(34)
        .label_font(font(LEGEND_SIZE))
        .background_style(WHITE.mix(0.88))
        .border_style(RGBColor(170, 170, 170))
        .draw()
}

/// Corner preference for most figures: top right, top left, bottom right, bottom left.
pub(crate) const UPPER_RIGHT_FIRST: [SeriesLabelPosition; 4] = [
    SeriesLabelPosition::UpperRight,
    SeriesLabelPosition::UpperLeft,
    SeriesLabelPosition::LowerRight,
    SeriesLabelPosition::LowerLeft,
];

/// Gap between the legend and the plotting area's border, in pixels.
const LEGEND_MARGIN: f64 = 12.0;

/// Writes `message` in the middle of the plotting area (for empty input).
pub(crate) fn annotate_empty<DB: DrawingBackend>(
    chart: &mut Chart<'_, DB>,
    x: &Axis,
    y: &Axis,
    message: &str,
) -> Result<(), DrawError<DB>> {
    let style = font_at(DESC_SIZE, RGBColor(120, 120, 120), HPos::Center, VPos::Center);
    chart.draw_series(std::iter::once(Text::new(message.to_string(), (x.at(0.5), y.at(0.5)), style)))?;
    Ok(())
}

/// A line style for the legend and the series.
#[derive(Clone, Copy)]
pub(crate) struct Stroke {
    pub(crate) style: ShapeStyle,
    pub(crate) dashed: bool,
}

impl Stroke {
    pub(crate) fn solid(color: RGBColor, width: u32) -> Self {
        Self { style: color.stroke_width(width), dashed: false }
    }

    pub(crate) fn dashed(color: RGBColor, width: u32) -> Self {
        Self { style: color.stroke_width(width), dashed: true }
    }
}

/// Draws a polyline (with `None` as a break) clipped to the axes, as one legend entry if
/// `label` is given. Long, monotone-in-x pieces are thinned to a few points per pixel column,
/// keeping each column's extremes, so SVG files stay small.
pub(crate) fn draw_line<'a, DB: DrawingBackend + 'a>(
    chart: &mut Chart<'a, DB>,
    x: &Axis,
    y: &Axis,
    points: impl IntoIterator<Item = Option<(f64, f64)>>,
    stroke: Stroke,
    label: Option<&str>,
    legend: &mut Legend,
) -> Result<(), DrawError<DB>> {
    let pieces: Vec<Vec<(f64, f64)>> = clip_polyline(points, (x.lo, x.hi), (y.lo, y.hi))
        .into_iter()
        .map(|piece| thin(piece, x.lo, x.hi, 2400))
        .collect();
    for piece in &pieces {
        legend.add_polyline(piece);
    }
    if let Some(label) = label {
        legend.add_label(label);
    }
    let style = stroke.style;
    let anno = if stroke.dashed {
        chart.draw_series(pieces.into_iter().map(|p| DashedPathElement::new(p, 9, 6, style)))?
    } else {
        chart.draw_series(pieces.into_iter().map(|p| PathElement::new(p, style)))?
    };
    if let Some(label) = label {
        let anno = anno.label(label);
        if stroke.dashed {
            anno.legend(move |(lx, ly)| DashedPathElement::new(vec![(lx, ly), (lx + 24, ly)], 7, 4, style));
        } else {
            anno.legend(move |(lx, ly)| PathElement::new(vec![(lx, ly), (lx + 24, ly)], style));
        }
    }
    Ok(())
}

/// Keeps at most about four points per column of `columns` across `[lo, hi]` (first, lowest,
/// highest, last), if the piece is long and its x never decreases; otherwise returns it as is.
pub(crate) fn thin(piece: Vec<(f64, f64)>, lo: f64, hi: f64, columns: usize) -> Vec<(f64, f64)> {
    if piece.len() <= columns * 4 || !piece.windows(2).all(|w| w[0].0 <= w[1].0) || !(hi > lo) {
        return piece;
    }
    let column = |px: f64| (((px - lo) / (hi - lo)) * columns as f64).floor() as i64;
    let mut out = Vec::with_capacity(columns * 4);
    let mut i = 0;
    while i < piece.len() {
        let c = column(piece[i].0);
        let mut j = i;
        let (mut min_k, mut max_k) = (i, i);
        while j < piece.len() && column(piece[j].0) == c {
            if piece[j].1 < piece[min_k].1 {
                min_k = j;
            }
            if piece[j].1 > piece[max_k].1 {
                max_k = j;
            }
            j += 1;
        }
        let mut keep = [i, min_k, max_k, j - 1];
        keep.sort_unstable();
        let mut last = usize::MAX;
        for k in keep {
            if k != last {
                out.push(piece[k]);
                last = k;
            }
        }
        i = j;
    }
    out
}

/// Colour swatches with their names at the right end of a line `y` pixels
/// from the top (outside the plotting area, where bars cannot hide them).
pub(crate) fn draw_header_legend<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    entries: &[(&str, RGBColor)],
    y: i32,
) -> Result<(), DrawError<DB>> {
    let (w, _) = root.dim_in_pixel();
    let style = font_at(LEGEND_SIZE, INK, HPos::Left, VPos::Center);
    let item_w = |name: &str| 22 + 6 + measure(LEGEND_SIZE, name).0 as i32 + 18;
    let total: i32 = entries.iter().map(|(name, _)| item_w(name)).sum();
    let mut x0 = w as i32 - 24 - total;
    for (name, color) in entries {
        root.draw(&Rectangle::new([(x0, y - 8), (x0 + 22, y + 8)], color.mix(0.85).filled()))?;
        root.draw(&Text::new(*name, (x0 + 28, y), style.clone()))?;
        x0 += item_w(name);
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn legend_grid_records_lines_and_rects() {
        let x = Axis::linear(0.0, 1.0, 5, false);
        let y = Axis::linear(0.0, 1.0, 5, false);
        let mut legend = Legend::new(&x, &y);
        // A diagonal from the bottom left to the top right, and a bar in the bottom right.
        legend.add_polyline(&[(0.0, 0.0), (1.0, 1.0)]);
        legend.add_rect((0.8, 0.0), (1.0, 0.2));
        assert!(legend.crowding(0.7, 1.0, 0.7, 1.0) > 0, "upper right crossed by the diagonal");
        assert_eq!(legend.crowding(0.0, 0.3, 0.7, 1.0), 0, "upper left is free");
        assert!(legend.crowding(0.85, 0.95, 0.0, 0.1) > 0, "bar marked");
        legend.add_point((f64::NAN, 0.5));
        legend.add_polyline(&[(0.0, f64::INFINITY), (1.0, 0.0)]);
        legend.add_rect((f64::NAN, 0.0), (1.0, 1.0));
    }

    #[test]
    fn thinning_keeps_extremes_and_ends() {
        let piece: Vec<(f64, f64)> =
            (0..100_000).map(|i| (i as f64 * 1e-4, (i as f64 * 0.01).sin())).collect();
        let thinned = thin(piece.clone(), 0.0, 10.0, 1000);
        assert!(thinned.len() <= 4000, "{}", thinned.len());
        assert_eq!(thinned.first(), piece.first());
        assert_eq!(thinned.last(), piece.last());
        let max = thinned.iter().map(|p| p.1).fold(f64::MIN, f64::max);
        assert!(max > 0.9999);
        let short = vec![(0.0, 1.0), (1.0, 2.0)];
        assert_eq!(thin(short.clone(), 0.0, 1.0, 1), short);
    }
}
