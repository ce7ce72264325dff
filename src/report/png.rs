//! PNG copies of the SVG charts, rendered in-process with resvg.
//!
//! Text uses the machine's system fonts (DejaVu Sans where installed); on a machine with none,
//! the PNGs still show every line and marker, only without lettering, and the SVGs remain
//! the complete figures.

use crate::error::{Error, Result};
use resvg::{tiny_skia, usvg};
use std::path::Path;
use std::sync::Arc;

/// Renders SVG documents to PNG with one font database.
pub struct Renderer {
    options: usvg::Options<'static>,
}

impl Default for Renderer {
    fn default() -> Self {
        Self::new()
    }
}

impl Renderer {
    /// A renderer with the system fonts loaded.
    pub fn new() -> Self {
        let mut fonts = usvg::fontdb::Database::new();
        fonts.load_system_fonts();
        let options = usvg::Options {
            fontdb: Arc::new(fonts),
            ..usvg::Options::default()
        };
        Self { options }
    }

    /// The PNG bytes of `svg`, or why it could not be rendered.
    pub fn render(&self, svg: &str) -> std::result::Result<Vec<u8>, String> {
        let tree = usvg::Tree::from_str(svg, &self.options).map_err(|e| e.to_string())?;
        let size = tree.size().to_int_size();
        let mut pixmap =
            tiny_skia::Pixmap::new(size.width(), size.height()).ok_or("empty image")?;
        pixmap.fill(tiny_skia::Color::WHITE);
        resvg::render(&tree, tiny_skia::Transform::default(), &mut pixmap.as_mut());
        pixmap.encode_png().map_err(|e| e.to_string())
    }
}

/// Writes a PNG beside every chart `(file.svg, svg)` into `dir`; returns the PNG file names.
pub fn write_all(dir: &Path, charts: &[(String, String)]) -> Result<Vec<String>> {
    let renderer = Renderer::new();
    let mut names = Vec::with_capacity(charts.len());
    for (file, svg) in charts {
        let png = file.replace(".svg", ".png");
        let path = dir.join(&png);
        let bytes = renderer
            .render(svg)
            .map_err(|e| Error::io(&path, std::io::Error::other(e)))?;
        std::fs::write(&path, bytes).map_err(|e| Error::io(&path, e))?;
        names.push(png);
    }
    Ok(names)
}
