//! Silo panels side by side, one per model: scatter panels of particle layers and heat maps
//! of a field on cells, with a colour bar.

use super::escape;
use std::fmt::Write;

/// The frame of side-by-side silo panels: the SVG opened with a white page and the title,
/// and the scale (pixels per d) and panel size (pixels).
struct PanelFrame {
    out: String,
    scale: f64,
    pw: f64,
    ph: f64,
}

impl PanelFrame {
    /// `count` panels of a silo `width` x `height` (d), `extra` pixels of room on the right.
    fn new(title: &str, width: f64, height: f64, count: usize, extra: f64) -> Self {
        let scale = (300.0 / width).min(560.0 / height);
        let (pw, ph) = (width * scale, height * scale);
        let total_w = 20.0 + count as f64 * (pw + 30.0) + extra;
        let total_h = ph + 80.0;
        let mut out = String::new();
        let _ = write!(
            out,
            r#"<svg xmlns="http://www.w3.org/2000/svg" width="{total_w:.0}" height="{total_h:.0}" viewBox="0 0 {total_w:.0} {total_h:.0}" font-family="DejaVu Sans, sans-serif" font-size="12"><rect width="100%" height="100%" fill="white"/>"#
        );
        let _ = write!(
            out,
            r#"<text x="{:.1}" y="20" text-anchor="middle" font-size="14">{}</text>"#,
            total_w / 2.0,
            escape(title)
        );
        Self { out, scale, pw, ph }
    }

    /// Top-left corner (pixels) of panel `k`.
    fn origin(&self, k: usize) -> (f64, f64) {
        (20.0 + k as f64 * (self.pw + 30.0), 40.0)
    }

    /// Draws panel `k`'s frame and `caption` below it.
    fn outline(&mut self, k: usize, caption: &str) {
        let (ox, oy) = self.origin(k);
        let (pw, ph) = (self.pw, self.ph);
        let _ = write!(
            self.out,
            r#"<rect x="{ox:.1}" y="{oy}" width="{pw:.1}" height="{ph:.1}" fill="none" stroke="black"/><text x="{:.1}" y="{:.1}" text-anchor="middle">{}</text>"#,
            ox + pw / 2.0,
            oy + ph + 20.0,
            escape(caption)
        );
    }
}

/// One scatter panel: its title and points `(x, z, colour index)`.
pub type Panel = (String, Vec<(f64, f64, usize)>);

/// Scatter panels side by side, one per model: points `(x, z, colour index)`; even colours
/// filled black, odd ones white with a black rim (readable in grey scale).
pub fn layer_panels(title: &str, width: f64, height: f64, panels: &[Panel]) -> String {
    let mut frame = PanelFrame::new(title, width, height, panels.len(), 0.0);
    let (scale, ph) = (frame.scale, frame.ph);
    for (k, (name, points)) in panels.iter().enumerate() {
        frame.outline(
            k,
            &format!("{name} (x across, z up; {width} d x {height} d)"),
        );
        let (ox, oy) = frame.origin(k);
        let r = (0.5 * scale).max(0.6);
        for &(x, z, colour) in points {
            let (cx, cy) = (ox + x * scale, oy + ph - z * scale);
            let fill = if colour % 2 == 0 { "black" } else { "white" };
            let _ = write!(
                frame.out,
                r#"<circle cx="{cx:.1}" cy="{cy:.1}" r="{r:.2}" fill="{fill}" stroke="black" stroke-width="0.3"/>"#
            );
        }
    }
    frame.out.push_str("</svg>\n");
    frame.out
}

/// One heat-map panel: its title and a row-major grid (`z` outer) of `nx` cells across, each
/// `bin` (d) square, from the floor up.
pub struct HeatPanel {
    /// Panel title.
    pub title: String,
    /// Cells across x.
    pub nx: usize,
    /// Cell width (d).
    pub bin: f64,
    /// Values, `values[iz * nx + ix]`; NaN cells are left blank.
    pub values: Vec<f64>,
}

/// Heat-map panels side by side over a silo `width` x `height` (d), coloured from white (`lo`)
/// through blue to black (`hi`), with a colour bar labelled `label` (readable in grey scale).
pub fn heat_panels(
    title: &str,
    width: f64,
    height: f64,
    panels: &[HeatPanel],
    range: (f64, f64),
    label: &str,
) -> String {
    let (lo, hi) = range;
    let mut frame = PanelFrame::new(title, width, height, panels.len(), 90.0);
    let (scale, ph) = (frame.scale, frame.ph);
    let colour = |v: f64| {
        let t = ((v - lo) / (hi - lo)).clamp(0.0, 1.0);
        // White to mid blue to near black: monotone in lightness.
        let (r, g, b) = if t < 0.5 {
            let u = t / 0.5;
            (
                255.0 * (1.0 - u) + 40.0 * u,
                255.0 * (1.0 - u) + 90.0 * u,
                255.0 * (1.0 - u) + 200.0 * u,
            )
        } else {
            let u = (t - 0.5) / 0.5;
            (
                40.0 * (1.0 - u),
                90.0 * (1.0 - u),
                200.0 * (1.0 - u) + 30.0 * u,
            )
        };
        format!("rgb({r:.0},{g:.0},{b:.0})")
    };
    for (k, panel) in panels.iter().enumerate() {
        let (ox, oy) = frame.origin(k);
        let cell = panel.bin * scale;
        for (i, &v) in panel.values.iter().enumerate() {
            if v.is_nan() {
                continue;
            }
            let (ix, iz) = (i % panel.nx, i / panel.nx);
            let (x, y) = (ox + ix as f64 * cell, oy + ph - (iz + 1) as f64 * cell);
            if y + cell < oy {
                continue;
            }
            let _ = write!(
                frame.out,
                r#"<rect x="{x:.2}" y="{y:.2}" width="{:.2}" height="{:.2}" fill="{}"/>"#,
                cell + 0.05,
                cell + 0.05,
                colour(v)
            );
        }
        // The frame over the cells, so that edge cells do not hide it.
        frame.outline(k, &panel.title);
    }
    // Colour bar, right of the last panel.
    let (bx, oy) = frame.origin(panels.len());
    let bx = bx + 10.0;
    let mut out = frame.out;
    let steps = 20;
    for k in 0..steps {
        let v = lo + (hi - lo) * (k as f64 + 0.5) / steps as f64;
        let y = oy + ph - (k + 1) as f64 * ph / steps as f64;
        let _ = write!(
            out,
            r#"<rect x="{bx:.1}" y="{y:.2}" width="16" height="{:.2}" fill="{}"/>"#,
            ph / steps as f64 + 0.05,
            colour(v)
        );
    }
    let _ = write!(
        out,
        r#"<rect x="{bx:.1}" y="{oy}" width="16" height="{ph:.1}" fill="none" stroke="black"/><text x="{:.1}" y="{:.1}">{hi}</text><text x="{:.1}" y="{:.1}">{lo}</text><text x="{:.1}" y="{:.1}">{}</text>"#,
        bx + 20.0,
        oy + 10.0,
        bx + 20.0,
        oy + ph,
        bx,
        oy + ph + 20.0,
        escape(label)
    );
    out.push_str("</svg>\n");
    out
}
