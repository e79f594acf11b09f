//! Latency figures for real-time engineers: HdrHistogram-style percentile curves, and
//! histograms with a log-scaled count axis, one series per hop or transport.

use std::path::{Path, PathBuf};

use plotters::backend::DrawingBackend;
use plotters::chart::SeriesLabelPosition;
use plotters::coord::Shift;
use plotters::drawing::DrawingArea;
use plotters::element::Rectangle;
use plotters::style::Color;

use crate::axis::{Axis, extent, format_count, format_sig, pad, positive_extent, usable};
use crate::chart::{self, Frame, LINE_WIDTH, Legend, Stroke};
use crate::{DrawResult, Figure, Format, PlotError, render};

/// Use a log value axis when the largest value is this many times the smallest.
const LOG_RATIO: f64 = 20.0;

/// Most nines shown on the percentile axis (99.99999 %).
const MAX_NINES: f64 = 7.0;

/// Latency against percentile, the x axis stretched as `1/(1−p)` so the tail gets room.
///
/// Ticks read 0 %, 90 %, 99 %, 99.9 %, … as in HdrHistogram's plots. The latency axis is
/// logarithmic when values span more than a factor of 20, linear from zero otherwise. Each
/// legend entry quotes the curve's p50, p99 and maximum.
#[derive(Debug, Clone, Default)]
pub struct PercentileCurves {
    /// Figure title, e.g. `"Sensor-to-actuator latency"`.
    pub title: String,
    /// Unit of the values, e.g. `"µs"`.
    pub unit: String,
    /// One `(name, points)` per hop or transport; points are `(percentile in 0..=100, value)`.
    pub curves: Vec<(String, Vec<(f64, f64)>)>,
}

/// One histogram bucket: `(low, high, count)`, the bounds in the plot's unit.
pub type Bucket = (f64, f64, u64);

/// Latency histograms with a log-scaled count axis, several series overlaid.
///
/// The latency axis is logarithmic when the buckets span more than a factor of 20 and are
/// positive. Buckets with a zero count are not drawn.
#[derive(Debug, Clone, Default)]
pub struct LogCountHistogram {
    /// Figure title, e.g. `"Detector-to-controller latency"`.
    pub title: String,
    /// Unit of the bucket bounds, e.g. `"µs"`.
    pub unit: String,
    /// One `(name, buckets)` per series, e.g. `("shm", …)`.
    pub series: Vec<(String, Vec<Bucket>)>,
}

/// Writes the percentile-curve figure as `dir/stem.png` and/or `dir/stem.svg`.
pub fn render_percentile_curves(
    plot: &PercentileCurves,
    dir: &Path,
    stem: &str,
    formats: &[Format],
) -> Result<Vec<PathBuf>, PlotError> {
    render(plot, dir, stem, formats)
}

/// Writes the log-count histogram as `dir/stem.png` and/or `dir/stem.svg`.
pub fn render_log_count_histogram(
    plot: &LogCountHistogram,
    dir: &Path,
    stem: &str,
    formats: &[Format],
) -> Result<Vec<PathBuf>, PlotError> {
    render(plot, dir, stem, formats)
}

/// `-log10(1 − p/100)`: 0 at 0 %, 1 at 90 %, 2 at 99 %…; `None` at 100 % and outside 0..100.
fn nines(p: f64) -> Option<f64> {
    (p.is_finite() && (0.0..100.0).contains(&p)).then(|| -(1.0 - p / 100.0).log10()).filter(|x| x.is_finite())
}

/// The label of `k` nines: `0%`, `90%`, `99%`, `99.9%`, …
fn nines_label(k: usize) -> String {
    match k {
        0 => "0%".to_string(),
        1 => "90%".to_string(),
        2 => "99%".to_string(),
        k => format!("99.{}%", "9".repeat(k - 2)),
    }
}

/// The percentile axis from 0 % to a little past the largest usable percentile (at least 99 %).
fn percentile_axis(max_nines: Option<f64>) -> Axis {
    let n = max_nines.map_or(3.0, |m| (m + 0.12).clamp(2.0, MAX_NINES));
    let count = (n + 1e-9).floor() as usize;
    let major: Vec<f64> = (0..=count).map(|k| k as f64).collect();
    let labels = (0..=count).map(nines_label).collect();
    // Light lines at 50 % and 75 %, and at 2×, 5× within each later decade.
    let mut minor = vec![2f64.log10(), 4f64.log10()];
    for k in 1..=count {
        minor.extend([k as f64 + 2f64.log10(), k as f64 + 5f64.log10()].into_iter().filter(|m| *m < n));
    }
    Axis { lo: 0.0, hi: n, log: false, major, minor, labels }
}

/// The value axis: log if the values span decades, else linear from zero (or the minimum).
fn value_axis(values: impl Iterator<Item = f64> + Clone) -> Option<Axis> {
    let (lo, hi) = extent(values.clone())?;
    match positive_extent(values) {
        Some((plo, phi)) if lo > 0.0 && phi / plo > LOG_RATIO => Some(Axis::log(plo, phi, 0.04)),
        _ => {
            let base = if lo >= 0.0 { 0.0 } else { lo };
            let (a, b) = pad(base, hi, 0.04);
            Some(Axis::linear(if lo >= 0.0 { 0.0 } else { a }, b, 8, true))
        }
    }
}

/// The value at percentile `p` on a curve sorted by percentile, linearly interpolated.
fn value_at(points: &[(f64, f64)], p: f64) -> Option<f64> {
    let i = points.partition_point(|q| q.0 < p);
    if i < points.len() && points[i].0 == p {
        return Some(points[i].1);
    }
    if i == 0 || i == points.len() {
        return None;
    }
    let (a, b) = (points[i - 1], points[i]);
    Some(a.1 + (p - a.0) / (b.0 - a.0) * (b.1 - a.1))
}

impl Figure for PercentileCurves {
    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> DrawResult<DB> {
        let curves: Vec<(&str, Vec<(f64, f64)>)> = self
            .curves
            .iter()
            .map(|(name, pts)| {
                let mut pts: Vec<(f64, f64)> =
                    pts.iter().copied().filter(|(p, v)| (0.0..=100.0).contains(p) && usable(*v)).collect();
                pts.sort_by(|a, b| a.0.total_cmp(&b.0));
                (name.as_str(), pts)
            })
            .collect();
        let max_nines = extent(curves.iter().flat_map(|(_, c)| c.iter().filter_map(|q| nines(q.0))));
        let x = percentile_axis(max_nines.map(|e| e.1));
        let values = curves.iter().flat_map(|(_, c)| c.iter().map(|q| q.1));
        let y_axis = value_axis(values);
        let empty = y_axis.is_none();
        let y = y_axis.unwrap_or_else(|| Axis::linear(0.0, 1.0, 5, true));
        let unit = self.unit.as_str();
        let y_desc = match (unit.is_empty(), y.log) {
            (true, false) => "latency".to_string(),
            (true, true) => "latency (log scale)".to_string(),
            (false, false) => format!("latency [{unit}]"),
            (false, true) => format!("latency [{unit}] (log scale)"),
        };
        let frame = Frame { title: &self.title, x_desc: "percentile", y_desc: &y_desc, y_grid: true };
        let mut chart = chart::build(root, &frame, &x, &y)?;
        let mut legend = Legend::new(&x, &y);
        let suffix = if unit.is_empty() { String::new() } else { format!(" {unit}") };
        for (i, (name, pts)) in curves.iter().enumerate() {
            let line = pts.iter().map(|&(p, v)| Some((nines(p)?, y.to_plot(v)?)));
            let mut stats = Vec::new();
            for (tag, p) in [("p50", 50.0), ("p99", 99.0)] {
                if let Some(v) = value_at(pts, p) {
                    stats.push(format!("{tag} {}", format_sig(v, 3)));
                }
            }
            if let Some(max) = pts.iter().map(|q| q.1).reduce(f64::max) {
                stats.push(format!("max {}", format_sig(max, 3)));
            }
            let label = if stats.is_empty() {
                name.to_string()
            } else {
                format!("{name}: {}{suffix}", stats.join(", "))
            };
            let stroke = Stroke::solid(chart::color(i), LINE_WIDTH);
            chart::draw_line(&mut chart, &x, &y, line, stroke, Some(&label), &mut legend)?;
        }
        if empty {
            chart::annotate_empty(&mut chart, &x, &y, "no latency samples")?;
        }
        // Percentile curves rise to the right: the top left is usually free.
        let preference = [
            SeriesLabelPosition::UpperLeft,
            SeriesLabelPosition::LowerRight,
            SeriesLabelPosition::UpperRight,
            SeriesLabelPosition::LowerLeft,
        ];
        chart::draw_legend(&mut chart, &legend, &preference)
    }
}

/// One bucket ready to draw: x range in plot coordinates and its count.
struct Bar {
    x0: f64,
    x1: f64,
    count: u64,
}

impl Figure for LogCountHistogram {
    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> DrawResult<DB> {
        let buckets = || {
            self.series
                .iter()
                .flat_map(|(_, b)| b.iter())
                .filter(|(lo, hi, c)| *c > 0 && usable(*lo) && usable(*hi))
        };
        let bounds = buckets().flat_map(|(lo, hi, _)| [*lo, *hi]);
        let log_x = match (extent(bounds.clone()), positive_extent(buckets().map(|b| b.1))) {
            (Some((lo, hi)), Some((phi_lo, _))) => {
                let lo_pos =
                    positive_extent(buckets().map(|b| b.0)).map_or(phi_lo / 2.0, |e| e.0.min(phi_lo));
                lo >= 0.0 && hi / lo_pos > LOG_RATIO
            }
            _ => false,
        };
        // In log x, a bucket starting at or below zero is drawn from half its upper bound.
        let span = |lo: f64, hi: f64| -> Option<(f64, f64)> {
            let (lo, hi) = if lo <= hi { (lo, hi) } else { (hi, lo) };
            if log_x {
                if hi <= 0.0 {
                    return None;
                }
                let lo = if lo > 0.0 { lo } else { hi / 2.0 };
                Some((lo.log10(), hi.log10()))
            } else {
                Some((lo, hi))
            }
        };
        let x = match extent(buckets().filter_map(|b| span(b.0, b.1)).flat_map(|(a, b)| [a, b])) {
            Some((lo, hi)) if log_x => Axis::log(10f64.powf(lo), 10f64.powf(hi), 0.02),
            Some((lo, hi)) => {
                let (lo, hi) = pad(lo, hi, 0.02);
                Axis::linear(lo, hi, 10, false)
            }
            None => Axis::linear(0.0, 1.0, 5, false),
        };
        let max_count = buckets().map(|b| b.2).max();
        let y = Axis::log(0.6, max_count.map_or(10.0, |m| m as f64 * 1.6), 0.0);
        let unit = self.unit.as_str();
        let x_desc = match (unit.is_empty(), log_x) {
            (true, false) => "latency".to_string(),
            (true, true) => "latency (log scale)".to_string(),
            (false, false) => format!("latency [{unit}]"),
            (false, true) => format!("latency [{unit}] (log scale)"),
        };
        let frame = Frame { title: &self.title, x_desc: &x_desc, y_desc: "count (log scale)", y_grid: true };
        let mut chart = chart::build(root, &frame, &x, &y)?;
        let mut legend = Legend::new(&x, &y);
        let bottom = y.lo;
        for (i, (name, series)) in self.series.iter().enumerate() {
            let color = chart::color(i);
            let mut bars: Vec<Bar> = series
                .iter()
                .filter(|(lo, hi, c)| *c > 0 && usable(*lo) && usable(*hi))
                .filter_map(|&(lo, hi, count)| span(lo, hi).map(|(x0, x1)| Bar { x0, x1, count }))
                .collect();
            bars.sort_by(|a, b| a.x0.total_cmp(&b.x0));
            let total: u64 = series.iter().map(|b| b.2).fold(0u64, u64::saturating_add);
            let top = |b: &Bar| (b.count as f64).log10().min(y.hi);
            let clip = |v: f64| v.clamp(x.lo, x.hi);
            bars.iter().for_each(|b| legend.add_rect((b.x0, bottom), (b.x1, top(b))));
            let label = format!("{name} (n = {})", format_count(total));
            legend.add_label(label.clone());
            chart
                .draw_series(bars.iter().filter(|b| b.x1 > x.lo && b.x0 < x.hi).map(|b| {
                    Rectangle::new([(clip(b.x0), bottom), (clip(b.x1), top(b))], color.mix(0.3).filled())
                }))?
                .label(label)
                .legend(move |(lx, ly)| {
                    Rectangle::new([(lx, ly - 6), (lx + 24, ly + 6)], color.mix(0.5).filled())
                });
            // Outline along the bar tops, dropping to the bottom at gaps.
            let tol = (x.hi - x.lo) * 1e-9;
            let mut outline: Vec<Option<(f64, f64)>> = Vec::with_capacity(bars.len() * 2 + 2);
            let mut prev_x1: Option<f64> = None;
            for b in &bars {
                match prev_x1 {
                    Some(p) if b.x0 <= p + tol => {}
                    Some(p) => outline.extend([Some((p, bottom)), None, Some((b.x0, bottom))]),
                    None => outline.push(Some((b.x0, bottom))),
                }
                outline.extend([Some((b.x0, top(b))), Some((b.x1, top(b)))]);
                prev_x1 = Some(prev_x1.map_or(b.x1, |p| p.max(b.x1)));
            }
            if let Some(p) = prev_x1 {
                outline.push(Some((p, bottom)));
            }
            chart::draw_line(&mut chart, &x, &y, outline, Stroke::solid(color, 1), None, &mut legend)?;
        }
        if max_count.is_none() {
            chart::annotate_empty(&mut chart, &x, &y, "no latency samples")?;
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
    fn percentile_curves_write_png_and_svg() {
        let dir = TempDir::new("percentiles");
        let plot = gallery::percentile_curves();
        let paths = render_percentile_curves(&plot, dir.path(), "percentiles", &Format::ALL).unwrap();
        check_outputs(&paths, &plot.title);
    }

    #[test]
    fn log_count_histogram_writes_png_and_svg() {
        let dir = TempDir::new("logcount");
        let plot = gallery::log_count_histogram();
        let paths = render_log_count_histogram(&plot, dir.path(), "logcount", &Format::ALL).unwrap();
        check_outputs(&paths, &plot.title);
    }

    #[test]
    fn percentile_axis_reads_as_nines() {
        let x = percentile_axis(nines(99.999));
        assert_eq!(x.labels, ["0%", "90%", "99%", "99.9%", "99.99%", "99.999%"]);
        assert!((nines(99.9).unwrap() - 3.0).abs() < 1e-9);
        assert_eq!(nines(100.0), None);
        assert_eq!(nines(f64::NAN), None);
    }

    #[test]
    fn degenerate_latency_plots_do_not_panic() {
        let dir = TempDir::new("latency-degenerate");
        let nan = f64::NAN;
        let curves = [
            PercentileCurves::default(),
            PercentileCurves {
                title: "one".into(),
                unit: "µs".into(),
                curves: vec![("a".into(), vec![(50.0, 10.0)]), ("empty".into(), vec![])],
            },
            PercentileCurves {
                title: "junk".into(),
                unit: String::new(),
                curves: vec![(
                    "a".into(),
                    vec![(100.0, 5.0), (nan, 1.0), (-5.0, 1.0), (50.0, nan), (10.0, -3.0)],
                )],
            },
            PercentileCurves {
                title: "flat".into(),
                unit: "µs".into(),
                curves: vec![("a".into(), vec![(0.0, 7.0), (99.0, 7.0), (99.9999999, 7.0)])],
            },
        ];
        for (i, plot) in curves.iter().enumerate() {
            render_percentile_curves(plot, dir.path(), &format!("pc{i}"), &Format::ALL).unwrap();
        }
        let hists = [
            LogCountHistogram::default(),
            LogCountHistogram {
                title: "zero counts".into(),
                unit: "µs".into(),
                series: vec![("a".into(), vec![(0.0, 1.0, 0)]), ("b".into(), vec![])],
            },
            LogCountHistogram {
                title: "junk".into(),
                unit: "µs".into(),
                series: vec![(
                    "a".into(),
                    vec![(nan, 1.0, 3), (5.0, 5.0, 1), (0.0, 0.0, 2), (9.0, 3.0, u64::MAX)],
                )],
            },
            LogCountHistogram {
                title: "log from zero".into(),
                unit: "µs".into(),
                series: vec![("a".into(), vec![(0.0, 1.0, 10), (1.0, 10.0, 100), (10.0, 1000.0, 1)])],
            },
        ];
        for (i, plot) in hists.iter().enumerate() {
            render_log_count_histogram(plot, dir.path(), &format!("h{i}"), &Format::ALL).unwrap();
        }
    }
}
