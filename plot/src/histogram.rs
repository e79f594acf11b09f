//! Histogram of inter-event intervals, with the minimum, median and mean marked.

use std::path::{Path, PathBuf};

use plotters::backend::DrawingBackend;
use plotters::coord::Shift;
use plotters::drawing::DrawingArea;
use plotters::element::Rectangle;
use plotters::style::Color;

use crate::axis::{Axis, extent, format_count, format_sig, pad, usable};
use crate::chart::{self, Frame, Legend, Stroke};
use crate::{DrawResult, Figure, Format, PlotError, render};

/// Most bins drawn, whatever `bins` asks for.
const MAX_BINS: usize = 2000;

/// Distribution of the times between consecutive events.
#[derive(Debug, Clone, Default)]
pub struct IntervalHistogram {
    /// Figure title, e.g. `"Example 1: inter-event intervals"`.
    pub title: String,
    /// The intervals in seconds (negative, NaN and infinite entries are skipped).
    pub intervals_s: Vec<f64>,
    /// Number of equal-width bins between the smallest and largest interval (clamped to
    /// 1..=2000; 0 means 40).
    pub bins: usize,
}

/// Writes the interval histogram as `dir/stem.png` and/or `dir/stem.svg`.
pub fn render_interval_histogram(
    plot: &IntervalHistogram,
    dir: &Path,
    stem: &str,
    formats: &[Format],
) -> Result<Vec<PathBuf>, PlotError> {
    render(plot, dir, stem, formats)
}

/// A time unit chosen so the largest value reads as a number ≥ 1: name and seconds per unit.
pub(crate) fn time_unit(max_s: f64) -> (&'static str, f64) {
    if max_s >= 1.0 {
        ("s", 1.0)
    } else if max_s >= 1e-3 {
        ("ms", 1e-3)
    } else if max_s >= 1e-6 {
        ("µs", 1e-6)
    } else {
        ("ns", 1e-9)
    }
}

/// Counts of `values` in `bins` equal bins over `[lo, hi]` (the last bin includes `hi`).
fn bin_counts(values: &[f64], lo: f64, hi: f64, bins: usize) -> Vec<u64> {
    let mut counts = vec![0u64; bins];
    let width = (hi - lo) / bins as f64;
    for v in values {
        let k = if width > 0.0 { ((v - lo) / width).floor() } else { 0.0 };
        let k = (k.max(0.0) as usize).min(bins - 1);
        counts[k] += 1;
    }
    counts
}

/// The median of sorted values.
fn median(sorted: &[f64]) -> Option<f64> {
    let n = sorted.len();
    match n {
        0 => None,
        _ if n % 2 == 1 => Some(sorted[n / 2]),
        _ => Some((sorted[n / 2 - 1] + sorted[n / 2]) / 2.0),
    }
}

impl Figure for IntervalHistogram {
    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> DrawResult<DB> {
        let mut values: Vec<f64> =
            self.intervals_s.iter().copied().filter(|v| usable(*v) && *v >= 0.0).collect();
        values.sort_by(f64::total_cmp);
        let (unit, per_unit) = time_unit(values.last().copied().unwrap_or(1.0));
        let scaled: Vec<f64> = values.iter().map(|v| v / per_unit).collect();
        let bins = match self.bins {
            0 => 40,
            b => b.min(MAX_BINS),
        };
        let (lo, hi) = match extent(scaled.iter().copied()) {
            Some((lo, hi)) if hi > lo => (lo, hi),
            Some((v, _)) => {
                // All intervals equal: one bar centred on the value.
                let half = if v > 0.0 { v * 0.05 } else { 0.5 };
                (v - half, v + half)
            }
            None => (0.0, 1.0),
        };
        let bins = if extent(scaled.iter().copied()).is_some_and(|(a, b)| a == b) { 1 } else { bins };
        let counts = bin_counts(&scaled, lo, hi, bins);
        let max_count = counts.iter().copied().max().unwrap_or(0);

        let (xl, xh) = pad(lo, hi, 0.03);
        let x = Axis::linear(xl, xh, 10, false);
        let y = Axis::counts(max_count.max(1) as f64 * 1.08, 8);
        let x_desc = format!("inter-event interval [{unit}]");
        let frame =
            Frame { title: &self.title, x_desc: &x_desc, y_desc: "number of intervals", y_grid: true };
        let mut chart = chart::build(root, &frame, &x, &y)?;
        let mut legend = Legend::new(&x, &y);

        let width = (hi - lo) / bins as f64;
        let bar = chart::color(0);
        let bars = counts.iter().enumerate().filter(|(_, c)| **c > 0).map(|(k, c)| {
            let x0 = lo + width * k as f64;
            [(x0, 0.0), (x0 + width, *c as f64)]
        });
        let bars: Vec<[(f64, f64); 2]> = bars.collect();
        bars.iter().for_each(|[a, b]| legend.add_rect(*a, *b));
        let bars_label = format!("intervals (n = {})", format_count(values.len() as u64));
        legend.add_label(bars_label.clone());
        chart
            .draw_series(bars.iter().map(|r| Rectangle::new(*r, bar.mix(0.55).filled())))?
            .label(bars_label)
            .legend(move |(lx, ly)| {
                Rectangle::new([(lx, ly - 6), (lx + 24, ly + 6)], bar.mix(0.55).filled())
            });
        if bins <= 300 {
            chart.draw_series(bars.iter().map(|r| Rectangle::new(*r, bar.stroke_width(1))))?;
        }

        if !values.is_empty() {
            let mean = scaled.iter().sum::<f64>() / scaled.len() as f64;
            let marks = [
                ("min", scaled.first().copied(), chart::color(1)),
                ("median", median(&scaled), chart::color(2)),
                ("mean", Some(mean), chart::color(3)),
            ];
            for (name, value, color) in marks {
                let Some(v) = value.filter(|v| usable(*v)) else { continue };
                let label = format!("{name} = {} {unit}", format_sig(v, 3));
                let line = [Some((v, y.lo)), Some((v, y.hi))];
                chart::draw_line(
                    &mut chart,
                    &x,
                    &y,
                    line,
                    Stroke::dashed(color, 2),
                    Some(&label),
                    &mut legend,
                )?;
            }
        } else {
            chart::annotate_empty(&mut chart, &x, &y, "no intervals (fewer than two events)")?;
        }
        chart::draw_legend(&mut chart, &legend, &chart::UPPER_RIGHT_FIRST)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::gallery;
    use crate::test_util::{TempDir, check_outputs};

    #[test]
    fn interval_histogram_writes_png_and_svg() {
        let dir = TempDir::new("intervals");
        let plot = gallery::interval_histogram();
        let paths = render_interval_histogram(&plot, dir.path(), "intervals", &Format::ALL).unwrap();
        check_outputs(&paths, &plot.title);
    }

    #[test]
    fn degenerate_histograms_do_not_panic() {
        let dir = TempDir::new("intervals-degenerate");
        let cases = [
            IntervalHistogram::default(),
            IntervalHistogram { title: "one".into(), intervals_s: vec![0.25], bins: 10 },
            IntervalHistogram { title: "equal".into(), intervals_s: vec![0.1; 50], bins: 20 },
            IntervalHistogram { title: "zeros".into(), intervals_s: vec![0.0; 5], bins: 20 },
            IntervalHistogram {
                title: "junk".into(),
                intervals_s: vec![f64::NAN, f64::INFINITY, -1.0, 1e-12, 2e-12],
                bins: usize::MAX,
            },
        ];
        for (i, plot) in cases.iter().enumerate() {
            render_interval_histogram(plot, dir.path(), &format!("case{i}"), &Format::ALL).unwrap();
        }
    }

    #[test]
    fn binning_puts_the_maximum_in_the_last_bin() {
        assert_eq!(bin_counts(&[0.0, 0.5, 1.0], 0.0, 1.0, 2), vec![1, 2]);
        assert_eq!(median(&[1.0, 2.0, 4.0, 8.0]), Some(3.0));
        assert_eq!(time_unit(0.02), ("ms", 1e-3));
    }
}
