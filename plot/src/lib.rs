//! Figures of etcosim runs and reproductions, written as PNG and SVG files.
//!
//! The crate is data in, files out: each figure is a plain struct of numbers and labels
//! ([`TrajectoryPlot`], [`ControlPlot`], [`IntervalHistogram`], [`L2GainPlot`],
//! [`PercentileCurves`], [`LogCountHistogram`], [`TableComparison`]) and one `render_*`
//! function per figure draws it into `dir/stem.png` and/or `dir/stem.svg` and returns the paths
//! it wrote. Nothing here reads a clock, a scenario or a report; the CLI builds the structs.
//!
//! The figures follow Section 5 of Ghodrat & Marquez: state trajectories with the event
//! instants marked, the zero-order-held actuator signal, and the "verification of
//! L2-gain" plot of the Section 5 inequality `∫|z|²/∫|w|² ≤ Γ² + μ(x₀)/∫|w|²`, on a log axis. For real-time
//! engineers there are latency percentile curves (HdrHistogram style, x axis `1/(1−p)`) and
//! log-count latency histograms; for `reproduce`, bars comparing our numbers with the paper's
//! tables; for `sweep`, what the runs measured against the swept delay or loss ([`SweepPlot`]).
//!
//! Text is drawn with DejaVu Sans, embedded in the crate, so a machine without any font
//! installed renders the same PNG. SVG files keep text as `<text>` elements (selectable and
//! editable) naming `DejaVu Sans, Verdana, sans-serif`; the layout was measured with DejaVu
//! Sans, whose glyphs are as wide as any common sans-serif, so a viewer's fallback face fits.
//!
//! Input is taken as it comes from a simulation: NaN and infinite samples are skipped, empty
//! or constant series give a labelled empty chart or a padded range, and no input panics.

mod axis;
mod breakdown;
mod chart;
mod comparison;
pub mod gallery;
mod histogram;
mod l2gain;
mod latency;
mod sweep;
mod text;
mod trajectory;

use std::collections::BTreeSet;
use std::fmt;
use std::path::{Path, PathBuf};
use std::str::FromStr;

use plotters::backend::DrawingBackend;
use plotters::coord::Shift;
use plotters::drawing::{DrawingArea, DrawingAreaErrorKind, IntoDrawingArea};
use plotters::prelude::{BitMapBackend, SVGBackend};
use plotters::style::WHITE;

pub use breakdown::{HopBar, STAGES, StageBreakdown, render_stage_breakdown};
pub use comparison::{ComparisonRow, TableComparison, render_table_comparison};
pub use histogram::{IntervalHistogram, render_interval_histogram};
pub use l2gain::{L2Curve, L2GainPlot, render_l2_gain};
pub use latency::{
    Bucket, LogCountHistogram, PercentileCurves, render_log_count_histogram, render_percentile_curves,
};
pub use sweep::{SweepPanel, SweepPlot, render_sweep};
pub use trajectory::{ControlPlot, TrajectoryPlot, render_control, render_trajectory};

/// An output file format.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum Format {
    /// Portable Network Graphics, a raster image (text rasterised from the embedded font).
    Png,
    /// Scalable Vector Graphics, text kept as `<text>` elements.
    Svg,
}

impl Format {
    /// Both formats, PNG first.
    pub const ALL: [Format; 2] = [Format::Png, Format::Svg];

    /// The file extension, without the dot: `"png"` or `"svg"`.
    pub fn extension(self) -> &'static str {
        match self {
            Format::Png => "png",
            Format::Svg => "svg",
        }
    }
}

impl fmt::Display for Format {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.extension())
    }
}

impl FromStr for Format {
    type Err = PlotError;

    /// Parses `png` or `svg` (any case).
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        match s.to_ascii_lowercase().as_str() {
            "png" => Ok(Format::Png),
            "svg" => Ok(Format::Svg),
            _ => Err(PlotError::UnknownFormat { name: s.to_string() }),
        }
    }
}

/// Why a figure could not be written. Every variant names the file or the input at fault.
#[derive(Debug, thiserror::Error)]
pub enum PlotError {
    /// The file stem is empty, or is not a plain file name (contains a path separator, `..`).
    #[error("invalid plot file stem {stem:?}: must be a plain, non-empty file name")]
    InvalidStem {
        /// The stem as given.
        stem: String,
    },
    /// A format name other than `png` or `svg`.
    #[error("unknown plot format {name:?}: expected png or svg")]
    UnknownFormat {
        /// The name as given.
        name: String,
    },
    /// The output directory could not be created.
    #[error("cannot create plot directory {}: {source}", path.display())]
    CreateDir {
        /// The directory.
        path: PathBuf,
        /// The underlying error.
        source: std::io::Error,
    },
    /// Drawing or encoding the figure failed (for PNG this includes writing the file).
    #[error("cannot draw {}: {message}", path.display())]
    Draw {
        /// The file being drawn.
        path: PathBuf,
        /// What plotters or the encoder reported.
        message: String,
    },
    /// Writing the SVG file failed.
    #[error("cannot write {}: {source}", path.display())]
    Write {
        /// The file.
        path: PathBuf,
        /// The underlying error.
        source: std::io::Error,
    },
    /// The embedded font could not be loaded (a build problem, never the input's fault).
    #[error("cannot draw {}: the embedded font failed to load", path.display())]
    Font {
        /// The file that was to be drawn.
        path: PathBuf,
    },
}

/// The result of drawing onto one backend.
pub(crate) type DrawResult<DB> = Result<(), DrawingAreaErrorKind<<DB as DrawingBackend>::ErrorType>>;

/// A figure that can be drawn on any plotters backend.
pub(crate) trait Figure {
    /// Image size in pixels (width, height).
    fn size(&self) -> (u32, u32) {
        (1200, 700)
    }

    /// Draws the whole figure onto `root`, which is already filled white.
    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> DrawResult<DB>;
}

/// Draws `figure` once per distinct format into `dir/stem.<ext>`, creating `dir` if needed.
pub(crate) fn render(
    figure: &impl Figure,
    dir: &Path,
    stem: &str,
    formats: &[Format],
) -> Result<Vec<PathBuf>, PlotError> {
    if stem.is_empty() || stem == "." || stem == ".." || stem.contains(['/', '\\', '\0']) {
        return Err(PlotError::InvalidStem { stem: stem.to_string() });
    }
    let formats: BTreeSet<Format> = formats.iter().copied().collect();
    if formats.is_empty() {
        return Ok(Vec::new());
    }
    std::fs::create_dir_all(dir)
        .map_err(|source| PlotError::CreateDir { path: dir.to_path_buf(), source })?;
    let (w, h) = figure.size();
    let size = (w.clamp(100, 8000), h.clamp(100, 8000));
    let mut written = Vec::with_capacity(formats.len());
    for format in formats {
        let path = dir.join(format!("{stem}.{}", format.extension()));
        if !text::ensure_font() {
            return Err(PlotError::Font { path });
        }
        let draw_error =
            |e: &dyn fmt::Display| PlotError::Draw { path: path.clone(), message: e.to_string() };
        match format {
            Format::Png => {
                let root = text::Canvas::raster(BitMapBackend::new(&path, size)).into_drawing_area();
                root.fill(&WHITE).map_err(|e| draw_error(&e))?;
                figure.draw(&root).map_err(|e| draw_error(&e))?;
                root.present().map_err(|e| draw_error(&e))?;
            }
            Format::Svg => {
                let mut svg = String::new();
                {
                    let root =
                        text::Canvas::vector(SVGBackend::with_string(&mut svg, size)).into_drawing_area();
                    root.fill(&WHITE).map_err(|e| draw_error(&e))?;
                    figure.draw(&root).map_err(|e| draw_error(&e))?;
                    root.present().map_err(|e| draw_error(&e))?;
                }
                std::fs::write(&path, svg)
                    .map_err(|source| PlotError::Write { path: path.clone(), source })?;
            }
        }
        written.push(path);
    }
    Ok(written)
}

#[cfg(test)]
pub(crate) mod test_util {
    //! Temp directories and output checks shared by the figure tests.

    use std::path::{Path, PathBuf};
    use std::sync::atomic::{AtomicUsize, Ordering};

    /// A unique directory under the system temp dir, removed on drop.
    pub(crate) struct TempDir(pub(crate) PathBuf);

    impl TempDir {
        pub(crate) fn new(name: &str) -> Self {
            static COUNTER: AtomicUsize = AtomicUsize::new(0);
            let n = COUNTER.fetch_add(1, Ordering::Relaxed);
            let dir =
                std::env::temp_dir().join(format!("etcosim-plot-test-{}-{name}-{n}", std::process::id()));
            let _ = std::fs::remove_dir_all(&dir);
            Self(dir)
        }

        pub(crate) fn path(&self) -> &Path {
            &self.0
        }
    }

    impl Drop for TempDir {
        fn drop(&mut self) {
            let _ = std::fs::remove_dir_all(&self.0);
        }
    }

    /// Checks that `paths` are one PNG and one SVG, well-formed enough, the SVG naming `title`.
    pub(crate) fn check_outputs(paths: &[PathBuf], title: &str) {
        assert_eq!(paths.len(), 2, "{paths:?}");
        for path in paths {
            let bytes = std::fs::read(path).expect("output exists");
            assert!(!bytes.is_empty(), "{} is empty", path.display());
            match path.extension().and_then(|e| e.to_str()) {
                Some("png") => {
                    assert!(bytes.starts_with(b"\x89PNG\r\n\x1a\n"), "{} is not PNG", path.display())
                }
                Some("svg") => {
                    let text = String::from_utf8(bytes).expect("SVG is UTF-8");
                    let start = text.trim_start();
                    assert!(
                        start.starts_with("<svg") || start.starts_with("<?xml"),
                        "{} is not SVG",
                        path.display()
                    );
                    assert!(text.trim_end().ends_with("</svg>"), "{} is not closed", path.display());
                    let escaped = title
                        .replace('&', "&amp;")
                        .replace('<', "&lt;")
                        .replace('>', "&gt;")
                        .replace('"', "&quot;")
                        .replace('\'', "&apos;");
                    assert!(text.contains(&escaped), "{} lacks the title {title:?}", path.display());
                }
                other => panic!("unexpected extension {other:?}"),
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::test_util::TempDir;

    #[test]
    fn format_names_round_trip() {
        for f in Format::ALL {
            assert_eq!(f.to_string().parse::<Format>().unwrap(), f);
        }
        assert_eq!("PNG".parse::<Format>().unwrap(), Format::Png);
        assert!(matches!("pdf".parse::<Format>(), Err(PlotError::UnknownFormat { .. })));
    }

    #[test]
    fn bad_stems_are_rejected_and_empty_formats_write_nothing() {
        let dir = TempDir::new("stems");
        let plot = IntervalHistogram { title: "t".into(), intervals_s: vec![0.1], bins: 10 };
        for stem in ["", "..", "a/b", "a\\b"] {
            let err = render_interval_histogram(&plot, dir.path(), stem, &Format::ALL).unwrap_err();
            assert!(matches!(err, PlotError::InvalidStem { .. }), "{stem}: {err}");
        }
        assert!(render_interval_histogram(&plot, dir.path(), "x", &[]).unwrap().is_empty());
        assert!(!dir.path().join("x.png").exists());
    }

    #[test]
    fn duplicate_formats_are_written_once() {
        let dir = TempDir::new("dups");
        let plot = IntervalHistogram { title: "t".into(), intervals_s: vec![0.1, 0.2], bins: 10 };
        let paths =
            render_interval_histogram(&plot, dir.path(), "h", &[Format::Svg, Format::Png, Format::Svg])
                .unwrap();
        assert_eq!(paths, vec![dir.path().join("h.png"), dir.path().join("h.svg")]);
    }

    #[test]
    fn unwritable_directory_is_an_error_naming_it() {
        let dir = TempDir::new("unwritable");
        std::fs::create_dir_all(dir.path()).unwrap();
        let file = dir.path().join("not-a-dir");
        std::fs::write(&file, b"x").unwrap();
        let plot = IntervalHistogram { title: "t".into(), intervals_s: vec![0.1], bins: 10 };
        let err = render_interval_histogram(&plot, &file.join("sub"), "h", &Format::ALL).unwrap_err();
        assert!(matches!(err, PlotError::CreateDir { .. }), "{err}");
        assert!(err.to_string().contains("not-a-dir"), "{err}");
    }

    #[test]
    fn output_is_deterministic() {
        let dir = TempDir::new("determinism");
        let plot = gallery::l2_gain();
        let a = render_l2_gain(&plot, dir.path(), "a", &Format::ALL).unwrap();
        let b = render_l2_gain(&plot, dir.path(), "b", &Format::ALL).unwrap();
        for (a, b) in a.iter().zip(&b) {
            assert_eq!(std::fs::read(a).unwrap(), std::fs::read(b).unwrap(), "{}", a.display());
        }
    }
}
