//! The paper's "Verification of L2-gain" figure: the inequality of Section 5, Example 1
//! (`eq_ex_gamma` in the paper's LaTeX), which every example checks,
//! `∫₀ᵗ|z|² / ∫₀ᵗ|w|²  ≤  Γ² + μ(x₀) / ∫₀ᵗ|w|²`, both sides against `t` on a log axis.
//!
//! The left side (solid) must stay under the right side (dashed, same colour) for the gain
//! bound to hold; the bound falls towards Γ² (the thin dark dashed line) as `∫|w|²` grows.

use std::path::{Path, PathBuf};

use plotters::backend::DrawingBackend;
use plotters::chart::SeriesLabelPosition;
use plotters::coord::Shift;
use plotters::drawing::DrawingArea;
use plotters::style::RGBColor;

use crate::axis::{Axis, extent, format_sig, positive_extent, usable};
use crate::chart::{self, Frame, INK, LINE_WIDTH, Legend, Stroke};
use crate::{DrawResult, Figure, Format, PlotError, render};

/// How far above the late values (second half of the run: ratios, bounds, and Γ²) the log
/// axis reaches, in decades. Both sides of the gain inequality can start near infinity at `t = 0`, where
/// `∫|w|²` is still zero; that early part is cut off at the top.
const HEADROOM_DECADES: f64 = 1.5;

/// How far below the late values the log axis reaches, in decades, so a ratio rising from zero
/// does not flatten everything else.
const FOOTROOM_DECADES: f64 = 3.0;

/// Legend text of the solid curves, the left side of the gain inequality.
const RATIO_LABEL: &str = "solid: ∫₀ᵗ|z|² / ∫₀ᵗ|w|²";

/// Legend text of the dashed curves, the right side of the gain inequality.
const BOUND_LABEL: &str = "dashed: Γ² + μ(x₀) / ∫₀ᵗ|w|²";

/// One scenario's two sides of the gain inequality against time.
#[derive(Debug, Clone, Default)]
pub struct L2Curve {
    /// Scenario name, e.g. `"Section 3 rule"` or `"continuous time"`.
    pub label: String,
    /// `∫₀ᵗ|z|² dτ / ∫₀ᵗ|w|² dτ` at each time of [`L2GainPlot::t`].
    pub ratio: Vec<f64>,
    /// `Γ² + μ(x₀) / ∫₀ᵗ|w|² dτ` at each time of [`L2GainPlot::t`].
    pub bound: Vec<f64>,
}

/// Ratio curves lying under their bound curves, and Γ², on a log axis.
#[derive(Debug, Clone, Default)]
pub struct L2GainPlot {
    /// Figure title, e.g. `"Example 1: verification of L2-gain (x₀ = 1)"`.
    pub title: String,
    /// Sample times in seconds, shared by all curves.
    pub t: Vec<f64>,
    /// One entry per scenario.
    pub curves: Vec<L2Curve>,
    /// The squared gain bound Γ² (drawn as a horizontal line if positive and finite).
    pub gamma_sq: f64,
}

/// Writes the L2-gain verification figure as `dir/stem.png` and/or `dir/stem.svg`.
pub fn render_l2_gain(
    plot: &L2GainPlot,
    dir: &Path,
    stem: &str,
    formats: &[Format],
) -> Result<Vec<PathBuf>, PlotError> {
    render(plot, dir, stem, formats)
}

impl L2GainPlot {
    /// The log axis: the late values with some room, the early extremes cut off.
    fn value_axis(&self) -> Option<Axis> {
        let gamma = (self.gamma_sq > 0.0 && usable(self.gamma_sq)).then_some(self.gamma_sq);
        let t_mid = extent(self.t.iter().copied()).map(|(a, b)| (a + b) / 2.0);
        let late = |i: usize| t_mid.is_some_and(|m| self.t.get(i).is_some_and(|t| *t >= m));
        let late_values = self.curves.iter().flat_map(|c| {
            c.ratio
                .iter()
                .enumerate()
                .chain(c.bound.iter().enumerate())
                .filter(move |(i, _)| late(*i))
                .map(|(_, v)| *v)
        });
        let all = self.curves.iter().flat_map(|c| c.ratio.iter().chain(&c.bound).copied()).chain(gamma);
        let (all_lo, all_hi) = positive_extent(all)?;
        let (lo, hi) = match positive_extent(late_values.chain(gamma)) {
            Some((core_lo, core_hi)) => (
                all_lo.max(core_lo * 10f64.powf(-FOOTROOM_DECADES)),
                all_hi.min(core_hi * 10f64.powf(HEADROOM_DECADES)),
            ),
            None => (all_lo, all_hi),
        };
        Some(Axis::log(lo.min(hi), hi, 0.04))
    }
}

impl Figure for L2GainPlot {
    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> DrawResult<DB> {
        let x = Axis::linear(
            extent(self.t.iter().copied()).map_or(0.0, |e| e.0),
            extent(self.t.iter().copied()).map_or(1.0, |e| e.1),
            10,
            false,
        );
        let value_axis = self.value_axis();
        let empty = value_axis.is_none();
        let y = value_axis.unwrap_or_else(|| Axis::log(0.01, 100.0, 0.0));
        let frame = Frame {
            title: &self.title,
            x_desc: "time t [s]",
            y_desc: "∫₀ᵗ|z|²dτ / ∫₀ᵗ|w|²dτ (log scale)",
            y_grid: true,
        };
        let mut chart = chart::build(root, &frame, &x, &y)?;
        let mut legend = Legend::new(&x, &y);

        let point = |t: f64, v: f64| match (usable(t), y.to_plot(v)) {
            (true, Some(p)) => Some((t, p)),
            _ => None,
        };
        // One legend entry per scenario (its colour), then what solid and dashed mean.
        for (i, curve) in self.curves.iter().enumerate() {
            let color = chart::color(i);
            let name = if curve.label.is_empty() { format!("curve {}", i + 1) } else { curve.label.clone() };
            let bound = self.t.iter().zip(&curve.bound).map(|(t, v)| point(*t, *v));
            let dashed = Stroke::dashed(color, LINE_WIDTH);
            chart::draw_line(&mut chart, &x, &y, bound, dashed, None, &mut legend)?;
            let ratio = self.t.iter().zip(&curve.ratio).map(|(t, v)| point(*t, *v));
            let solid = Stroke::solid(color, LINE_WIDTH);
            chart::draw_line(&mut chart, &x, &y, ratio, solid, Some(&name), &mut legend)?;
        }
        if !self.curves.is_empty() {
            let grey = RGBColor(110, 110, 110);
            let none = std::iter::empty();
            let (solid, dashed) = (Stroke::solid(grey, LINE_WIDTH), Stroke::dashed(grey, LINE_WIDTH));
            chart::draw_line(&mut chart, &x, &y, none.clone(), solid, Some(RATIO_LABEL), &mut legend)?;
            chart::draw_line(&mut chart, &x, &y, none, dashed, Some(BOUND_LABEL), &mut legend)?;
        }
        if let Some(g) = y.to_plot(self.gamma_sq).filter(|g| y.contains(*g)) {
            let line = [Some((x.lo, g)), Some((x.hi, g))];
            let label = format!("Γ² = {}", format_sig(self.gamma_sq, 4));
            chart::draw_line(&mut chart, &x, &y, line, Stroke::dashed(INK, 1), Some(&label), &mut legend)?;
        }
        if empty {
            chart::annotate_empty(&mut chart, &x, &y, "no finite positive values to plot")?;
        }
        // The bottom right is usually empty: ratios rise, bounds fall from the top left.
        let preference = [
            SeriesLabelPosition::LowerRight,
            SeriesLabelPosition::UpperRight,
            SeriesLabelPosition::LowerLeft,
            SeriesLabelPosition::UpperLeft,
        ];
        chart::draw_legend(&mut chart, &legend, &preference)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::gallery;
    use crate::test_util::{TempDir, check_outputs};

    #[test]
    fn l2_gain_writes_png_and_svg() {
        let dir = TempDir::new("l2");
        let plot = gallery::l2_gain();
        let paths = render_l2_gain(&plot, dir.path(), "l2", &Format::ALL).unwrap();
        check_outputs(&paths, &plot.title);
    }

    #[test]
    fn axis_keeps_ratios_and_gamma_but_cuts_the_early_bound() {
        let plot = gallery::l2_gain();
        let y = plot.value_axis().unwrap();
        assert!(y.contains(plot.gamma_sq.log10()));
        let huge = plot.curves[0].bound.iter().copied().filter(|b| b.is_finite()).fold(0.0, f64::max);
        assert!(y.hi < huge.log10(), "{} vs {}", y.hi, huge.log10());
    }

    #[test]
    fn degenerate_l2_plots_do_not_panic() {
        let dir = TempDir::new("l2-degenerate");
        let nan = f64::NAN;
        let cases = [
            L2GainPlot::default(),
            L2GainPlot { title: "gamma only".into(), gamma_sq: 0.25, ..Default::default() },
            L2GainPlot {
                title: "one point".into(),
                t: vec![0.0],
                curves: vec![L2Curve { label: String::new(), ratio: vec![0.1], bound: vec![1.0] }],
                gamma_sq: nan,
            },
            L2GainPlot {
                title: "junk".into(),
                t: vec![0.0, 1.0, 2.0, nan],
                curves: vec![L2Curve {
                    label: "x".into(),
                    ratio: vec![nan, 0.0, -1.0, 1.0],
                    bound: vec![f64::INFINITY, 1e308, 2.0],
                }],
                gamma_sq: -1.0,
            },
            L2GainPlot {
                title: "constant".into(),
                t: vec![0.0, 1.0, 2.0],
                curves: vec![L2Curve { label: "c".into(), ratio: vec![0.2; 3], bound: vec![0.2; 3] }],
                gamma_sq: 0.2,
            },
        ];
        for (i, plot) in cases.iter().enumerate() {
            render_l2_gain(plot, dir.path(), &format!("case{i}"), &Format::ALL).unwrap();
        }
    }
}
