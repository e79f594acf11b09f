//! Writes every sample figure as PNG and SVG, to look at after changing a renderer.
//!
//! `cargo run -p etcosim-plot --example gallery -- /tmp/gallery`

use std::path::PathBuf;

fn main() -> Result<(), etcosim_plot::PlotError> {
    let dir = std::env::args_os()
        .nth(1)
        .map_or_else(|| std::env::temp_dir().join("etcosim-gallery"), PathBuf::from);
    for path in etcosim_plot::gallery::render_all(&dir, &etcosim_plot::Format::ALL)? {
        println!("{}", path.display());
    }
    Ok(())
}
