//! Where a hop's time goes: one horizontal bar per hop of the loop, stacked
//! from the stages that add up to it (compute, publish, queue, wake), drawn
//! from their means (means add up; percentiles do not), with each hop's p50
//! and p99 of the total written beside its bar.

use std::path::{Path, PathBuf};

use plotters::backend::DrawingBackend;
use plotters::coord::Shift;
use plotters::drawing::DrawingArea;
use plotters::element::{PathElement, Rectangle, Text};
use plotters::style::text_anchor::{HPos, VPos};
use plotters::style::{Color, RGBColor};

use crate::axis::{Axis, format_sig, usable};
use crate::chart::{self, Frame, INK};
use crate::{DrawResult, Figure, Format, PlotError, render};

/// The stages in the order they are stacked, left to right.
pub const STAGES: [&str; 4] = ["compute", "publish", "queue", "wake"];

/// Height of one row, in pixels.
const ROW_PX: u32 = 70;

/// Half the height of a bar, as a fraction of its row.
const BAR_HALF: f64 = 0.3;

/// One hop: its name, the mean of each stage (in [`STAGES`] order) and the
/// total's p50 and p99, all in the figure's unit.
#[derive(Debug, Clone, Default)]
pub struct HopBar {
    /// e.g. `"plant → detector"`.
    pub label: String,
    /// Mean of compute, publish, queue and wake.
    pub stages: [f64; 4],
    /// p50 and p99 of the hop's total, if known.
    pub total_p50_p99: Option<(f64, f64)>,
}

/// A stacked bar per hop.
#[derive(Debug, Clone, Default)]
pub struct StageBreakdown {
    /// Figure title.
    pub title: String,
    /// Unit of the values, e.g. `"µs"`.
    pub unit: String,
    /// The hops, drawn top to bottom in this order.
    pub hops: Vec<HopBar>,
}

/// Writes the stacked figure as `dir/stem.png` and/or `dir/stem.svg`.
pub fn render_stage_breakdown(
    plot: &StageBreakdown,
    dir: &Path,
    stem: &str,
    formats: &[Format],
) -> Result<Vec<PathBuf>, PlotError> {
    render(plot, dir, stem, formats)
}

fn clean(v: f64) -> f64 {
    if usable(v) && v > 0.0 { v } else { 0.0 }
}

impl Figure for StageBreakdown {
    fn size(&self) -> (u32, u32) {
        let rows = u32::try_from(self.hops.len()).unwrap_or(u32::MAX);
        (1200, ROW_PX.saturating_mul(rows).saturating_add(170).max(360))
    }

    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> DrawResult<DB> {
        let n = self.hops.len();
        let widest =
            self.hops.iter().map(|h| h.stages.iter().copied().map(clean).sum::<f64>()).fold(0.0, f64::max);
        // Room on the right for the p50/p99 text.
        let hi = if widest > 0.0 { widest * 1.45 } else { 1.0 };
        let x = Axis::linear(0.0, hi, 8, true);
        let centre = |i: usize| (n - i) as f64 - 0.5;
        let y = Axis {
            lo: 0.0,
            hi: n.max(1) as f64,
            log: false,
            major: (0..n).map(centre).collect(),
            minor: Vec::new(),
            labels: self.hops.iter().map(|h| h.label.clone()).collect(),
        };
        let x_desc = if self.unit.is_empty() { "mean".to_string() } else { format!("mean [{}]", self.unit) };
        let frame = Frame { title: &self.title, x_desc: &x_desc, y_desc: "", y_grid: false };
        let mut chart = chart::build(root, &frame, &x, &y)?;
        let separator = RGBColor(225, 225, 225).stroke_width(1);
        chart.draw_series(
            (1..n).map(|k| PathElement::new(vec![(x.lo, k as f64), (x.hi, k as f64)], separator)),
        )?;
        let text_style = chart::font_at(13.0, INK, HPos::Left, VPos::Center);
        for (i, hop) in self.hops.iter().enumerate() {
            let c = centre(i);
            let mut left = 0.0;
            for (k, v) in hop.stages.iter().copied().map(clean).enumerate() {
                if v > 0.0 {
                    let bar = Rectangle::new(
                        [(left, c - BAR_HALF), (left + v, c + BAR_HALF)],
                        chart::color(k).mix(0.85).filled(),
                    );
                    chart.draw_series(std::iter::once(bar))?;
                }
                left += v;
            }
            let unit = if self.unit.is_empty() { String::new() } else { format!(" {}", self.unit) };
            let mut text = format!("mean {}{unit}", format_sig(left, 3));
            if let Some((p50, p99)) = hop.total_p50_p99 {
                text.push_str(&format!(", p50 {}, p99 {}", format_sig(p50, 3), format_sig(p99, 3)));
            }
            let gap = (x.hi - x.lo) * 0.006;
            chart.draw_series(std::iter::once(Text::new(text, (left + gap, c), text_style.clone())))?;
        }
        if n == 0 {
            chart::annotate_empty(&mut chart, &x, &y, "no hop was measured")?;
        }
        let swatches: Vec<(&str, RGBColor)> =
            STAGES.iter().enumerate().map(|(k, s)| (*s, chart::color(k))).collect();
        chart::draw_header_legend(root, &swatches, 56)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::test_util::{TempDir, check_outputs};

    #[test]
    fn the_breakdown_writes_png_and_svg_and_survives_junk() {
        let dir = TempDir::new("breakdown");
        let hop = |label: &str, stages: [f64; 4]| HopBar {
            label: label.into(),
            stages,
            total_p50_p99: Some((stages.iter().sum(), 2.0 * stages.iter().sum::<f64>())),
        };
        let plot = StageBreakdown {
            title: "where the hops' time goes".into(),
            unit: "µs".into(),
            hops: vec![
                hop("plant → detector", [3.0, 0.5, 9.0, 1.0]),
                hop("detector → controller", [1.0, 0.4, 20.0, 0.8]),
                hop("controller → plant", [0.5, 0.3, 30.0, 2.0]),
            ],
        };
        let paths = render_stage_breakdown(&plot, dir.path(), "breakdown", &Format::ALL).unwrap();
        check_outputs(&paths, &plot.title);
        let junk = StageBreakdown {
            title: "junk".into(),
            unit: String::new(),
            hops: vec![hop("nan", [f64::NAN, -1.0, f64::INFINITY, 0.0])],
        };
        render_stage_breakdown(&junk, dir.path(), "junk", &Format::ALL).unwrap();
        render_stage_breakdown(&StageBreakdown::default(), dir.path(), "empty", &Format::ALL).unwrap();
    }
}
