//! Our numbers next to the paper's tables, as grouped horizontal bars (one row per table
//! cell, e.g. "Ex1 static 10 s"), so long row labels stay horizontal and readable.

use std::path::{Path, PathBuf};

use plotters::backend::DrawingBackend;
use plotters::coord::Shift;
use plotters::drawing::DrawingArea;
use plotters::element::{PathElement, Rectangle, Text};
use plotters::style::text_anchor::{HPos, VPos};
use plotters::style::{Color, RGBColor};

use crate::axis::{Axis, format_sig, positive_extent, usable};
use crate::chart::{self, Frame, INK};
use crate::{DrawResult, Figure, Format, PlotError, render};

/// Height of one row of bars, in pixels.
const ROW_PX: u32 = 32;

/// Row labels longer than this many characters are shortened with an ellipsis.
const MAX_LABEL_CHARS: usize = 48;

/// Half the height of one bar, as a fraction of the row.
const BAR_HALF: f64 = 0.36;

/// Colour of our bars and of the paper's.
const OURS: RGBColor = chart::PALETTE[0];
const PAPER: RGBColor = chart::PALETTE[1];

/// One compared quantity: our value and, if the paper reports it, the paper's.
#[derive(Debug, Clone, Default)]
pub struct ComparisonRow {
    /// Row name, e.g. `"Ex1 static 10 s"`.
    pub label: String,
    /// Our value.
    pub ours: f64,
    /// The paper's value, if its table has one.
    pub paper: Option<f64>,
}

/// Grouped bars, ours against the paper's, one row per compared quantity.
#[derive(Debug, Clone, Default)]
pub struct TableComparison {
    /// Figure title, e.g. `"Number of samples: ours vs. paper (Tables 1–4)"`.
    pub title: String,
    /// The rows, drawn top to bottom in this order.
    pub rows: Vec<ComparisonRow>,
    /// Name and unit of the values, e.g. `"minimum inter-event time [s]"`.
    pub value_label: String,
    /// Whether the value axis is logarithmic (non-positive values then get no bar).
    pub log_scale: bool,
}

/// Writes the comparison figure as `dir/stem.png` and/or `dir/stem.svg`.
pub fn render_table_comparison(
    plot: &TableComparison,
    dir: &Path,
    stem: &str,
    formats: &[Format],
) -> Result<Vec<PathBuf>, PlotError> {
    render(plot, dir, stem, formats)
}

/// `label`, cut to [`MAX_LABEL_CHARS`] characters with an ellipsis.
fn short_label(label: &str) -> String {
    if label.chars().count() <= MAX_LABEL_CHARS {
        label.to_string()
    } else {
        let mut s: String = label.chars().take(MAX_LABEL_CHARS - 1).collect();
        s.push('…');
        s
    }
}

impl TableComparison {
    fn values(&self) -> impl Iterator<Item = f64> + Clone + '_ {
        self.rows.iter().flat_map(|r| std::iter::once(r.ours).chain(r.paper)).filter(|v| usable(*v))
    }

    /// The value axis, with room on the right for the value labels.
    fn value_axis(&self) -> Axis {
        if self.log_scale {
            let (lo, hi) = positive_extent(self.values()).unwrap_or((1.0, 10.0));
            Axis::log(lo / 2.0, hi * 3.0, 0.0)
        } else {
            let lo = self.values().fold(0.0f64, f64::min);
            let hi = self.values().fold(0.0f64, f64::max);
            let hi = if hi > 0.0 { hi * 1.14 } else { hi };
            let lo = if lo < 0.0 { lo * 1.14 } else { lo };
            Axis::linear(lo, hi, 8, true)
        }
    }
}

impl Figure for TableComparison {
    fn size(&self) -> (u32, u32) {
        let rows = u32::try_from(self.rows.len()).unwrap_or(u32::MAX);
        (1200, ROW_PX.saturating_mul(rows).saturating_add(150).max(500))
    }

    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> DrawResult<DB> {
        let n = self.rows.len();
        let x = self.value_axis();
        // Row i is centred at n - i - 0.5, so the first row is at the top.
        let centre = |i: usize| (n - i) as f64 - 0.5;
        let y = Axis {
            lo: 0.0,
            hi: n.max(1) as f64,
            log: false,
            major: (0..n).map(centre).collect(),
            minor: Vec::new(),
            labels: self.rows.iter().map(|r| short_label(&r.label)).collect(),
        };
        let frame = Frame { title: &self.title, x_desc: &self.value_label, y_desc: "", y_grid: false };
        let mut chart = chart::build(root, &frame, &x, &y)?;

        // Light separators between rows, in place of grid lines through the bars.
        let separator = RGBColor(225, 225, 225).stroke_width(1);
        chart.draw_series(
            (1..n).map(|k| PathElement::new(vec![(x.lo, k as f64), (x.hi, k as f64)], separator)),
        )?;
        let base = if x.log { x.lo } else { 0.0f64.clamp(x.lo, x.hi) };
        let value_style = chart::font_at(13.0, INK, HPos::Left, VPos::Center);
        let value_style_left = chart::font_at(13.0, INK, HPos::Right, VPos::Center);
        let missing_style = chart::font_at(13.0, RGBColor(130, 130, 130), HPos::Left, VPos::Center);
        for (i, row) in self.rows.iter().enumerate() {
            let c = centre(i);
            let bars = [(Some(row.ours), c, c + BAR_HALF, OURS), (row.paper, c - BAR_HALF, c, PAPER)];
            for (value, y0, y1, color) in bars {
                let label_y = (y0 + y1) / 2.0;
                let Some(v) = value else {
                    let text = Text::new("not in paper".to_string(), (base, label_y), missing_style.clone());
                    chart.draw_series(std::iter::once(text))?;
                    continue;
                };
                match x.to_plot(v) {
                    Some(p) => {
                        let end = p.clamp(x.lo, x.hi);
                        let bar = Rectangle::new([(base, y0), (end, y1)], color.mix(0.85).filled());
                        chart.draw_series(std::iter::once(bar))?;
                        // The value sits beyond the bar's end: right of it, or left for a bar
                        // pointing left of zero.
                        let gap = (x.hi - x.lo) * 0.004;
                        let text = if end < base {
                            Text::new(format_sig(v, 3), (end - gap, label_y), value_style_left.clone())
                        } else {
                            Text::new(format_sig(v, 3), (end + gap, label_y), value_style.clone())
                        };
                        chart.draw_series(std::iter::once(text))?;
                    }
                    None => {
                        let text = Text::new(format_sig(v, 3), (base, label_y), missing_style.clone());
                        chart.draw_series(std::iter::once(text))?;
                    }
                }
            }
        }
        if n == 0 {
            chart::annotate_empty(&mut chart, &x, &y, "no rows to compare")?;
        }
        // The two swatches at the right end of the title line (bars can reach
        // any corner of the plotting area, so the legend stays outside it).
        chart::draw_header_legend(root, &[("ours", OURS), ("paper", PAPER)], 30)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::gallery;
    use crate::test_util::{TempDir, check_outputs};

    #[test]
    fn comparison_writes_png_and_svg() {
        let dir = TempDir::new("comparison");
        for (stem, plot) in
            [("samples", gallery::samples_comparison()), ("min", gallery::min_interval_comparison())]
        {
            let paths = render_table_comparison(&plot, dir.path(), stem, &Format::ALL).unwrap();
            check_outputs(&paths, &plot.title);
        }
    }

    #[test]
    fn degenerate_comparisons_do_not_panic() {
        let dir = TempDir::new("comparison-degenerate");
        let row =
            |label: &str, ours: f64, paper: Option<f64>| ComparisonRow { label: label.into(), ours, paper };
        let cases = [
            TableComparison::default(),
            TableComparison { title: "log empty".into(), log_scale: true, ..Default::default() },
            TableComparison {
                title: "junk".into(),
                rows: vec![
                    row("nan", f64::NAN, Some(f64::INFINITY)),
                    row("zero", 0.0, Some(0.0)),
                    row("negative", -3.0, None),
                    row(&"very long label ".repeat(10), 1e9, Some(1e-9)),
                ],
                value_label: "x".into(),
                log_scale: true,
            },
            TableComparison {
                title: "linear negative".into(),
                rows: vec![row("a", -3.0, Some(2.0)), row("b", 0.0, None)],
                value_label: "x".into(),
                log_scale: false,
            },
        ];
        for (i, plot) in cases.iter().enumerate() {
            render_table_comparison(plot, dir.path(), &format!("case{i}"), &Format::ALL).unwrap();
        }
    }
}
