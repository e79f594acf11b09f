//! The figure of `etcosim sweep`: what a run measured against one swept
//! parameter (a delay, a loss rate), one small chart per measure, side by
//! side, all sharing the swept x axis. Points are the runs, joined by lines.

use std::path::{Path, PathBuf};

use plotters::backend::DrawingBackend;
use plotters::coord::Shift;
use plotters::drawing::DrawingArea;
use plotters::element::Circle;
use plotters::style::Color;

use crate::axis::{Axis, extent, usable};
use crate::chart::{self, Frame, LINE_WIDTH, Legend, Stroke, UPPER_RIGHT_FIRST};
use crate::{DrawResult, Figure, Format, PlotError, render};

/// One measure against the swept parameter: one or more series (e.g. p50 and p99).
#[derive(Debug, Clone, Default)]
pub struct SweepPanel {
    /// Chart title, e.g. `"loop latency"`.
    pub title: String,
    /// The y axis description, with its unit, e.g. `"µs"`.
    pub y_desc: String,
    /// `(label, value per point)`; NaN where a run has no value.
    pub series: Vec<(String, Vec<f64>)>,
}

/// Measures against a swept parameter, one panel each, in a grid of two columns.
#[derive(Debug, Clone, Default)]
pub struct SweepPlot {
    /// Figure title, e.g. `"example1-static: control delay"`.
    pub title: String,
    /// The x axis description, e.g. `"control delay [ms]"`.
    pub x_desc: String,
    /// The swept values, one per run.
    pub x: Vec<f64>,
    /// The panels.
    pub panels: Vec<SweepPanel>,
}

/// Writes the sweep figure as `dir/stem.png` and/or `dir/stem.svg`.
pub fn render_sweep(
    plot: &SweepPlot,
    dir: &Path,
    stem: &str,
    formats: &[Format],
) -> Result<Vec<PathBuf>, PlotError> {
    render(plot, dir, stem, formats)
}

impl Figure for SweepPlot {
    fn size(&self) -> (u32, u32) {
        let rows = self.panels.len().div_ceil(2).max(1) as u32;
        (1400, 80 + 420 * rows)
    }

    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> DrawResult<DB> {
        let root = root.titled(&self.title, chart::font(chart::TITLE_SIZE))?;
        let rows = self.panels.len().div_ceil(2).max(1);
        let areas = root.split_evenly((rows, 2));
        let (x_lo, x_hi) = extent(self.x.iter().copied()).unwrap_or((0.0, 1.0));
        let x = Axis::linear(x_lo, x_hi, 6, true);
        for (panel, area) in self.panels.iter().zip(&areas) {
            let values = panel.series.iter().flat_map(|(_, v)| v.iter().copied()).filter(|v| usable(*v));
            let (lo, hi) = extent(values).unwrap_or((0.0, 1.0));
            let y = Axis::linear(lo.min(0.0), hi, 6, true);
            let frame =
                Frame { title: &panel.title, x_desc: &self.x_desc, y_desc: &panel.y_desc, y_grid: true };
            let mut chart = chart::build(area, &frame, &x, &y)?;
            let mut legend = Legend::new(&x, &y);
            for (i, (label, v)) in panel.series.iter().enumerate() {
                let color = chart::color(i);
                let points: Vec<Option<(f64, f64)>> = self
                    .x
                    .iter()
                    .zip(v)
                    .map(|(a, b)| (usable(*a) && usable(*b)).then_some((*a, *b)))
                    .collect();
                let label = (panel.series.len() > 1).then_some(label.as_str());
                chart::draw_line(
                    &mut chart,
                    &x,
                    &y,
                    points.clone(),
                    Stroke::solid(color, LINE_WIDTH),
                    label,
                    &mut legend,
                )?;
                chart.draw_series(points.into_iter().flatten().map(|p| Circle::new(p, 5, color.filled())))?;
            }
            if panel.series.iter().all(|(_, v)| !v.iter().any(|v| usable(*v))) {
                chart::annotate_empty(&mut chart, &x, &y, "no values")?;
            }
            chart::draw_legend(&mut chart, &legend, &UPPER_RIGHT_FIRST)?;
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::test_util::{TempDir, check_outputs};

    #[test]
    fn a_sweep_figure_writes_png_and_svg_and_survives_gaps() {
        let dir = TempDir::new("sweep");
        let plot = SweepPlot {
            title: "example1-static: control delay".into(),
            x_desc: "control delay [ms]".into(),
            x: vec![0.0, 1.0, 2.0],
            panels: vec![
                SweepPanel {
                    title: "events".into(),
                    y_desc: "count".into(),
                    series: vec![("events".into(), vec![7.0, 7.0, 8.0])],
                },
                SweepPanel {
                    title: "loop latency".into(),
                    y_desc: "µs".into(),
                    series: vec![
                        ("p50".into(), vec![150.0, 1150.0, f64::NAN]),
                        ("p99".into(), vec![400.0, 1500.0, 2600.0]),
                    ],
                },
                SweepPanel {
                    title: "L2 ratio".into(),
                    y_desc: "ratio".into(),
                    series: vec![("ratio".into(), vec![f64::NAN; 3])],
                },
            ],
        };
        let paths = render_sweep(&plot, dir.path(), "sweep", &Format::ALL).unwrap();
        check_outputs(&paths, &plot.title);
        let empty = render_sweep(&SweepPlot::default(), dir.path(), "empty", &Format::ALL).unwrap();
        assert_eq!(empty.len(), 2);
    }
}
