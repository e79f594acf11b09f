//! State trajectories with the event instants marked, and the zero-order-held control signal
//! (the paper's "System's trajectory" and "Actuator signal" figures).

use std::path::{Path, PathBuf};

use plotters::backend::DrawingBackend;
use plotters::coord::Shift;
use plotters::drawing::DrawingArea;
use plotters::element::{Circle, PathElement};
use plotters::style::{Color, RGBColor};

use crate::axis::{Axis, extent, pad, usable};
use crate::chart::{self, Chart, DrawError, Frame, INK, LINE_WIDTH, Legend, Stroke};
use crate::{DrawResult, Figure, Format, PlotError, render};

/// Above this many events the markers on the curves are left out (the time-axis ticks stay).
const MAX_MARKED_EVENTS: usize = 400;

/// State trajectories `x_i(t)` against time, every event instant marked.
///
/// Each event is a tick along the bottom of the plot and, up to 400 events, a dot on every
/// curve at that instant (linearly interpolated between samples).
#[derive(Debug, Clone, Default)]
pub struct TrajectoryPlot {
    /// Figure title, e.g. `"Example 1: x₀ = 1, Section 3 rule"`.
    pub title: String,
    /// Sample times in seconds, ascending.
    pub t: Vec<f64>,
    /// One `(name, values)` per state, values aligned with `t`, e.g. `("x₁", …)`.
    pub states: Vec<(String, Vec<f64>)>,
    /// Instants in seconds at which the control was updated.
    pub event_times: Vec<f64>,
}

/// The control signal held between events, drawn as a staircase (zero-order hold).
#[derive(Debug, Clone, Default)]
pub struct ControlPlot {
    /// Figure title, e.g. `"Example 1: actuator signal"`.
    pub title: String,
    /// Instants in seconds at which the control was updated.
    pub event_times: Vec<f64>,
    /// One `(name, values)` per input: the value applied from each event until the next,
    /// aligned with `event_times`, e.g. `("u", …)`.
    pub inputs: Vec<(String, Vec<f64>)>,
    /// End of the simulation in seconds: the last value is held until then.
    pub t_end: f64,
}

/// Writes the trajectory figure as `dir/stem.png` and/or `dir/stem.svg`.
pub fn render_trajectory(
    plot: &TrajectoryPlot,
    dir: &Path,
    stem: &str,
    formats: &[Format],
) -> Result<Vec<PathBuf>, PlotError> {
    render(plot, dir, stem, formats)
}

/// Writes the control-signal figure as `dir/stem.png` and/or `dir/stem.svg`.
pub fn render_control(
    plot: &ControlPlot,
    dir: &Path,
    stem: &str,
    formats: &[Format],
) -> Result<Vec<PathBuf>, PlotError> {
    render(plot, dir, stem, formats)
}

/// The usable `(t, v)` samples of one series, sorted by time.
fn samples(t: &[f64], v: &[f64]) -> Vec<(f64, f64)> {
    let mut s: Vec<(f64, f64)> = t.iter().zip(v).map(|(t, v)| (*t, *v)).filter(|(t, _)| usable(*t)).collect();
    if !s.windows(2).all(|w| w[0].0 <= w[1].0) {
        s.sort_by(|a, b| a.0.total_cmp(&b.0));
    }
    s
}

/// Linear interpolation of sorted samples at `t`, `None` outside them or next to a NaN.
fn interpolate(s: &[(f64, f64)], t: f64) -> Option<f64> {
    let i = s.partition_point(|p| p.0 < t);
    let v = if i < s.len() && s[i].0 == t {
        s[i].1
    } else if i == 0 || i == s.len() {
        return None;
    } else {
        let (a, b) = (s[i - 1], s[i]);
        let f = (t - a.0) / (b.0 - a.0);
        if f.is_finite() { a.1 + f * (b.1 - a.1) } else { a.1 }
    };
    usable(v).then_some(v)
}

/// The time axis from `lo` to `hi` (or a unit range), kept exact.
fn time_axis(range: Option<(f64, f64)>) -> Axis {
    let (lo, hi) = range.unwrap_or((0.0, 1.0));
    // A single instant: show the second after it rather than negative time.
    let hi = if hi > lo { hi } else { lo + 1.0 };
    Axis::linear(lo, hi, 10, false)
}

/// The value axis around the usable values, padded 6 %.
fn value_axis(values: impl IntoIterator<Item = f64>) -> Axis {
    let (lo, hi) = extent(values).unwrap_or((-1.0, 1.0));
    let (lo, hi) = pad(lo, hi, 0.06);
    Axis::linear(lo, hi, 8, false)
}

/// Short ticks along the bottom of the plot at each event time, as one legend entry.
fn draw_event_rug<DB: DrawingBackend>(
    chart: &mut Chart<'_, DB>,
    x: &Axis,
    y: &Axis,
    events: &[f64],
    label: &str,
    legend: &mut Legend,
) -> Result<(), DrawError<DB>> {
    let (y0, y1) = (y.lo, y.at(0.035));
    for e in events.iter().filter(|e| x.contains(**e)) {
        legend.add_rect((*e, y0), (*e, y1));
    }
    legend.add_label(label);
    // Dense events would paint a solid band: fade each tick so density shows as darkness.
    let visible = events.iter().filter(|e| x.contains(**e)).count();
    let alpha = if visible > 300 { 0.35 } else { 0.9 };
    let style = INK.mix(alpha).stroke_width(1);
    let legend_style = INK.stroke_width(1);
    chart
        .draw_series(
            events
                .iter()
                .filter(|e| x.contains(**e))
                .map(|e| PathElement::new(vec![(*e, y0), (*e, y1)], style)),
        )?
        .label(label)
        .legend(move |(lx, ly)| PathElement::new(vec![(lx + 12, ly - 7), (lx + 12, ly + 7)], legend_style));
    Ok(())
}

/// `"events (n)"`, noting when the curve markers were left out.
fn events_label(n: usize, markers: bool) -> String {
    match (n, markers) {
        (0, _) => "events: none".to_string(),
        (1, _) => "1 event".to_string(),
        (n, true) => format!("{n} events"),
        (n, false) => format!("{n} events (ticks on the time axis)"),
    }
}

impl Figure for TrajectoryPlot {
    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> DrawResult<DB> {
        let series: Vec<(&str, Vec<(f64, f64)>)> =
            self.states.iter().map(|(name, v)| (name.as_str(), samples(&self.t, v))).collect();
        let events: Vec<f64> = self.event_times.iter().copied().filter(|e| usable(*e)).collect();
        let times = series.iter().flat_map(|(_, s)| s.iter().map(|p| p.0)).chain(events.iter().copied());
        let x = time_axis(extent(times));
        let y = value_axis(series.iter().flat_map(|(_, s)| s.iter().map(|p| p.1)));
        let frame = Frame { title: &self.title, x_desc: "time t [s]", y_desc: "state x(t)", y_grid: true };
        let mut chart = chart::build(root, &frame, &x, &y)?;
        let mut legend = Legend::new(&x, &y);

        let markers = events.len() <= MAX_MARKED_EVENTS;
        for (i, (name, s)) in series.iter().enumerate() {
            let color = chart::color(i);
            let points = s.iter().map(|&(t, v)| usable(v).then_some((t, v)));
            let stroke = Stroke::solid(color, LINE_WIDTH);
            chart::draw_line(&mut chart, &x, &y, points, stroke, Some(name), &mut legend)?;
            if markers {
                let dots: Vec<(f64, f64)> = events
                    .iter()
                    .filter_map(|&e| interpolate(s, e).map(|v| (e, v)))
                    .filter(|&(e, v)| x.contains(e) && y.contains(v))
                    .collect();
                dots.iter().for_each(|p| legend.add_point(*p));
                chart.draw_series(dots.into_iter().map(|p| Circle::new(p, 4, color.filled())))?;
            }
        }
        let label = events_label(events.len(), markers);
        draw_event_rug(&mut chart, &x, &y, &events, &label, &mut legend)?;
        if series.iter().all(|(_, s)| s.iter().all(|p| !usable(p.1))) {
            chart::annotate_empty(&mut chart, &x, &y, "no trajectory samples")?;
        }
        chart::draw_legend(&mut chart, &legend, &chart::UPPER_RIGHT_FIRST)
    }
}

impl ControlPlot {
    /// The `(event time, value)` pairs of one input, sorted by time, times usable.
    fn steps(&self, values: &[f64]) -> Vec<(f64, f64)> {
        samples(&self.event_times, values)
    }
}

/// The staircase through `steps` held until `end`: a break wherever a value is unusable.
fn staircase(steps: &[(f64, f64)], end: f64) -> Vec<Option<(f64, f64)>> {
    let mut out = Vec::with_capacity(steps.len() * 2 + 1);
    for (k, &(t, v)) in steps.iter().enumerate() {
        let next = steps.get(k + 1).map_or(end, |n| n.0).max(t);
        if usable(v) {
            out.push(Some((t, v)));
            out.push(Some((next, v)));
        } else {
            out.push(None);
        }
    }
    out
}

impl Figure for ControlPlot {
    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> DrawResult<DB> {
        let series: Vec<(&str, Vec<(f64, f64)>)> =
            self.inputs.iter().map(|(name, v)| (name.as_str(), self.steps(v))).collect();
        let events: Vec<f64> = self.event_times.iter().copied().filter(|e| usable(*e)).collect();
        let span = extent(events.iter().copied().chain(usable(self.t_end).then_some(self.t_end)));
        let end = span.map_or(1.0, |s| s.1);
        let x = time_axis(span);
        let y = value_axis(series.iter().flat_map(|(_, s)| s.iter().map(|p| p.1)));
        let frame =
            Frame { title: &self.title, x_desc: "time t [s]", y_desc: "control input u(t)", y_grid: true };
        let mut chart = chart::build(root, &frame, &x, &y)?;
        let mut legend = Legend::new(&x, &y);
        // A hairline at zero helps read the sign of the held value.
        if y.contains(0.0) {
            chart.draw_series(std::iter::once(PathElement::new(
                vec![(x.lo, 0.0), (x.hi, 0.0)],
                RGBColor(150, 150, 150).stroke_width(1),
            )))?;
        }
        for (i, (name, s)) in series.iter().enumerate() {
            let color = chart::color(i);
            let stroke = Stroke::solid(color, LINE_WIDTH);
            chart::draw_line(&mut chart, &x, &y, staircase(s, end), stroke, Some(name), &mut legend)?;
            // A value held for no time at all would be invisible as a step: show it as a dot.
            let instant = |k: usize| s.get(k + 1).map_or(end, |n| n.0) <= s[k].0;
            let dots = (0..s.len()).filter(|&k| instant(k) && usable(s[k].1)).map(|k| s[k]);
            chart.draw_series(
                dots.filter(|p| x.contains(p.0) && y.contains(p.1))
                    .map(|p| Circle::new(p, 4, color.filled())),
            )?;
        }
        draw_event_rug(&mut chart, &x, &y, &events, &events_label(events.len(), true), &mut legend)?;
        if series.iter().all(|(_, s)| s.iter().all(|p| !usable(p.1))) {
            chart::annotate_empty(&mut chart, &x, &y, "no control updates")?;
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
    fn trajectory_writes_png_and_svg() {
        let dir = TempDir::new("trajectory");
        let plot = gallery::trajectory();
        let paths = render_trajectory(&plot, dir.path(), "trajectory", &Format::ALL).unwrap();
        check_outputs(&paths, &plot.title);
    }

    #[test]
    fn control_writes_png_and_svg() {
        let dir = TempDir::new("control");
        let plot = gallery::control();
        let paths = render_control(&plot, dir.path(), "control", &Format::ALL).unwrap();
        check_outputs(&paths, &plot.title);
    }

    #[test]
    fn trajectory_with_4000_events_renders() {
        let dir = TempDir::new("trajectory-dense");
        let mut plot = gallery::trajectory();
        plot.event_times = (0..4000).map(|k| f64::from(k) * 10.0 / 4000.0).collect();
        let paths = render_trajectory(&plot, dir.path(), "dense", &Format::ALL).unwrap();
        check_outputs(&paths, &plot.title);
    }

    #[test]
    fn degenerate_trajectories_do_not_panic() {
        let dir = TempDir::new("trajectory-degenerate");
        let nan = f64::NAN;
        let cases = [
            TrajectoryPlot::default(),
            TrajectoryPlot {
                title: "one".into(),
                t: vec![1.0],
                states: vec![("x".into(), vec![2.0])],
                ..Default::default()
            },
            TrajectoryPlot {
                title: "flat".into(),
                t: vec![0.0, 1.0, 2.0],
                states: vec![("x".into(), vec![3.0; 3])],
                event_times: vec![0.0, 0.0, 1.0],
            },
            TrajectoryPlot {
                title: "nan".into(),
                t: vec![nan, 0.0, f64::INFINITY, 2.0, 1.0],
                states: vec![("x".into(), vec![1.0, nan, 2.0]), ("y".into(), vec![])],
                event_times: vec![nan, -f64::INFINITY, 5.0, 0.5],
            },
            TrajectoryPlot {
                title: "all nan".into(),
                t: vec![0.0, 0.0],
                states: vec![("x".into(), vec![nan, f64::INFINITY])],
                event_times: vec![0.0],
            },
        ];
        for (i, plot) in cases.iter().enumerate() {
            render_trajectory(plot, dir.path(), &format!("case{i}"), &Format::ALL).unwrap();
        }
    }

    #[test]
    fn degenerate_controls_do_not_panic() {
        let dir = TempDir::new("control-degenerate");
        let nan = f64::NAN;
        let cases = [
            ControlPlot::default(),
            ControlPlot {
                title: "one".into(),
                event_times: vec![0.0],
                inputs: vec![("u".into(), vec![1.0])],
                t_end: 0.0,
            },
            ControlPlot {
                title: "nan".into(),
                event_times: vec![0.0, nan, 2.0, 1.0],
                inputs: vec![("u".into(), vec![1.0, 2.0, nan]), ("v".into(), vec![])],
                t_end: nan,
            },
            ControlPlot {
                title: "t_end early".into(),
                event_times: vec![0.0, 5.0],
                inputs: vec![],
                t_end: 1.0,
            },
        ];
        for (i, plot) in cases.iter().enumerate() {
            render_control(plot, dir.path(), &format!("case{i}"), &Format::ALL).unwrap();
        }
    }

    #[test]
    fn staircase_holds_each_value_until_the_next_event() {
        let s = staircase(&[(0.0, 1.0), (1.0, -1.0), (3.0, 0.5)], 4.0);
        let expected = [(0.0, 1.0), (1.0, 1.0), (1.0, -1.0), (3.0, -1.0), (3.0, 0.5), (4.0, 0.5)];
        assert_eq!(s, expected.map(Some));
    }

    #[test]
    fn interpolation_is_linear_and_bounded() {
        let s = [(0.0, 0.0), (1.0, 2.0)];
        assert_eq!(interpolate(&s, 0.5), Some(1.0));
        assert_eq!(interpolate(&s, 1.0), Some(2.0));
        assert_eq!(interpolate(&s, 1.5), None);
        assert_eq!(interpolate(&[], 0.0), None);
    }
}
