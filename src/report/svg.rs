//! Minimal SVG charts: line/marker plots with labelled axes and a legend, and scatter panels.
//!
//! Styles differ by dash pattern and marker shape as well as colour, so models stay apart on
//! a grey-scale print.

use std::fmt::Write;

/// How a series is drawn.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Style {
    /// Stroke colour.
    pub colour: &'static str,
    /// SVG dash array ("" for solid).
    pub dash: &'static str,
    /// Marker: 0 none, 1 circle, 2 square, 3 triangle, 4 cross.
    pub marker: u8,
}

/// Distinct styles, in order of use.
pub const STYLES: [Style; 6] = [
    Style {
        colour: "#000000",
        dash: "",
        marker: 0,
    },
    Style {
        colour: "#d62728",
        dash: "8,4",
        marker: 1,
    },
    Style {
        colour: "#1f77b4",
        dash: "2,3",
        marker: 2,
    },
    Style {
        colour: "#2ca02c",
        dash: "10,3,2,3",
        marker: 3,
    },
    Style {
        colour: "#9467bd",
        dash: "4,4",
        marker: 4,
    },
    Style {
        colour: "#8c564b",
        dash: "1,2",
        marker: 1,
    },
];

/// One plotted series.
#[derive(Debug, Clone, PartialEq)]
pub struct Series {
    /// Legend label.
    pub label: String,
    /// Points `(x, y)` in data units.
    pub points: Vec<(f64, f64)>,
    /// Drawing style.
    pub style: Style,
    /// Draw markers only (no line).
    pub markers_only: bool,
}

/// A chart.
#[derive(Debug, Clone, PartialEq)]
pub struct Chart {
    /// Title above the plot.
    pub title: String,
    /// x-axis label with unit.
    pub x_label: String,
    /// y-axis label with unit.
    pub y_label: String,
    /// The series.
    pub series: Vec<Series>,
    /// Logarithmic x axis.
    pub log_x: bool,
    /// Logarithmic y axis.
    pub log_y: bool,
}

const W: f64 = 900.0;
const H: f64 = 420.0;
const LEFT: f64 = 70.0;
const RIGHT: f64 = 280.0;
const TOP: f64 = 40.0;
const BOTTOM: f64 = 55.0;

fn nice_ticks(lo: f64, hi: f64) -> Vec<f64> {
    let span = (hi - lo).max(1e-300);
    let raw = span / 5.0;
    let mag = 10f64.powf(raw.log10().floor());
    let step = [1.0, 2.0, 5.0, 10.0]
        .iter()
        .map(|m| m * mag)
        .find(|s| span / s <= 6.0)
        .unwrap_or(10.0 * mag);
    let mut t = (lo / step).ceil() * step;
    let mut ticks = Vec::new();
    while t <= hi + 1e-9 * span {
        ticks.push(if t.abs() < 1e-12 * span { 0.0 } else { t });
        t += step;
    }
    ticks
}

fn marker(out: &mut String, x: f64, y: f64, style: Style) {
    let c = style.colour;
    let _ = match style.marker {
        1 => write!(
            out,
            r#"<circle cx="{x:.1}" cy="{y:.1}" r="3.5" fill="white" stroke="{c}" stroke-width="1.5"/>"#
        ),
        2 => write!(
            out,
            r#"<rect x="{:.1}" y="{:.1}" width="7" height="7" fill="{c}"/>"#,
            x - 3.5,
            y - 3.5
        ),
        3 => write!(
            out,
            r#"<path d="M{x:.1},{:.1} L{:.1},{:.1} L{:.1},{:.1} Z" fill="none" stroke="{c}" stroke-width="1.5"/>"#,
            y - 4.5,
            x + 4.0,
            y + 3.0,
            x - 4.0,
            y + 3.0
        ),
        4 => write!(
            out,
            r#"<path d="M{:.1},{:.1} L{:.1},{:.1} M{:.1},{:.1} L{:.1},{:.1}" stroke="{c}" stroke-width="1.5"/>"#,
            x - 4.0,
            y - 4.0,
            x + 4.0,
            y + 4.0,
            x - 4.0,
            y + 4.0,
            x + 4.0,
            y - 4.0
        ),
        _ => Ok(()),
    };
}

/// Where the plot's axes reach, on their own scales (decimal exponents on a log axis), and how
/// data and tick values map to pixels.
struct Axes {
    /// Logarithmic x axis.
    log_x: bool,
    /// Logarithmic y axis.
    log_y: bool,
    /// Lowest and highest x on the axis scale.
    x: (f64, f64),
    /// Lowest and highest y on the axis scale.
    y: (f64, f64),
}

/// `v` on an axis's scale: its decimal logarithm on a log axis (non-positive values clamped
/// to 1e-300), else itself.
fn on_scale(log: bool, v: f64) -> f64 {
    if log { v.max(1e-300).log10() } else { v }
}

impl Axes {
    /// The ranges of `chart`'s shown points: x as they span (a degenerate span widened to 1),
    /// y from 0 on a linear axis, padded by 5 % at the top (and, log, at the bottom); the
    /// unit square when nothing is shown.
    fn of(chart: &Chart) -> Self {
        let pts: Vec<(f64, f64)> = chart
            .series
            .iter()
            .flat_map(|s| s.points.iter().copied())
            .filter(|p| chart.shows(p))
            .map(|(x, y)| (on_scale(chart.log_x, x), on_scale(chart.log_y, y)))
            .collect();
        let (mut x0, mut x1, mut y0, mut y1) = pts.iter().fold(
            (
                f64::INFINITY,
                f64::NEG_INFINITY,
                f64::INFINITY,
                f64::NEG_INFINITY,
            ),
            |a, p| (a.0.min(p.0), a.1.max(p.0), a.2.min(p.1), a.3.max(p.1)),
        );
        if !x0.is_finite() {
            (x0, x1, y0, y1) = (0.0, 1.0, 0.0, 1.0);
        }
        if x1 - x0 < 1e-12 {
            x1 = x0 + 1.0;
        }
        if !chart.log_y {
            y0 = y0.min(0.0);
        }
        let pad = 0.05 * (y1 - y0).max(1e-12);
        y1 += pad;
        if chart.log_y {
            y0 -= pad;
        }
        Self {
            log_x: chart.log_x,
            log_y: chart.log_y,
            x: (x0, x1),
            y: (y0, y1),
        }
    }

    /// Pixel column of `t` on the x axis's scale.
    fn column(&self, t: f64) -> f64 {
        let (x0, x1) = self.x;
        LEFT + (t - x0) / (x1 - x0) * (W - LEFT - RIGHT)
    }

    /// Pixel row of `t` on the y axis's scale.
    fn row(&self, t: f64) -> f64 {
        let (y0, y1) = self.y;
        H - BOTTOM - (t - y0) / (y1 - y0) * (H - TOP - BOTTOM)
    }

    /// Pixel column of data value `x`.
    fn sx(&self, x: f64) -> f64 {
        self.column(on_scale(self.log_x, x))
    }

    /// Pixel row of data value `y`.
    fn sy(&self, y: f64) -> f64 {
        self.row(on_scale(self.log_y, y))
    }
}

/// Tick values between `lo` and `hi` on an axis's scale: nice ticks, or on a log axis the
/// decades when there are at least two (nice ticks of the exponent can fall between them).
fn axis_ticks(lo: f64, hi: f64, log: bool) -> Vec<f64> {
    let t = nice_ticks(lo, hi);
    if log {
        let decades: Vec<f64> = (lo.ceil() as i64..=hi.floor() as i64)
            .map(|e| e as f64)
            .collect();
        if decades.len() >= 2 { decades } else { t }
    } else {
        t
    }
}

/// The style `s` is drawn in: a marker-only series always gets a marker, even in a line style
/// without one.
fn drawn_style(s: &Series) -> Style {
    if s.markers_only && s.style.marker == 0 {
        Style {
            marker: 2,
            ..s.style
        }
    } else {
        s.style
    }
}

/// The plot area's edges (pixels): left, right, top, bottom.
const PLOT: (f64, f64, f64, f64) = (LEFT, W - RIGHT, TOP, H - BOTTOM);

impl Chart {
    /// The chart as an SVG document.
    pub fn to_svg(&self) -> String {
        let axes = Axes::of(self);
        let mut out = String::new();
        self.write_frame(&mut out);
        self.write_ticks(&mut out, &axes);
        self.write_axis_labels(&mut out);
        self.write_series(&mut out, &axes);
        self.write_legend(&mut out);
        out.push_str("</svg>\n");
        out
    }

    /// Whether point `p` can be drawn: finite, and positive on a log axis.
    fn shows(&self, p: &(f64, f64)) -> bool {
        p.0.is_finite()
            && p.1.is_finite()
            && (!self.log_x || p.0 > 0.0)
            && (!self.log_y || p.1 > 0.0)
    }

    /// Opens the document: the white page, the title and the plot's outline.
    fn write_frame(&self, out: &mut String) {
        let _ = write!(
            out,
            r#"<svg xmlns="http://www.w3.org/2000/svg" width="{W}" height="{H}" viewBox="0 0 {W} {H}" font-family="DejaVu Sans, sans-serif" font-size="12">"#
        );
        let _ = write!(out, r#"<rect width="{W}" height="{H}" fill="white"/>"#);
        let _ = write!(
            out,
            r#"<text x="{:.1}" y="22" text-anchor="middle" font-size="14">{}</text>"#,
            W / 2.0,
            escape(&self.title)
        );
        let (px0, px1, py0, py1) = PLOT;
        let _ = write!(
            out,
            r#"<rect x="{px0}" y="{py0}" width="{}" height="{}" fill="none" stroke="black"/>"#,
            px1 - px0,
            py1 - py0
        );
    }

    /// Tick marks and their labels below the x axis and left of the y axis.
    fn write_ticks(&self, out: &mut String, axes: &Axes) {
        let (px0, _, _, py1) = PLOT;
        for t in axis_ticks(axes.x.0, axes.x.1, self.log_x) {
            let x = axes.column(t);
            let label = if self.log_x {
                format!("1e{}", (t * 100.0).round() / 100.0)
            } else {
                format!("{t}")
            };
            let _ = write!(
                out,
                r#"<line x1="{x:.1}" y1="{py1}" x2="{x:.1}" y2="{:.1}" stroke="black"/><text x="{x:.1}" y="{:.1}" text-anchor="middle">{label}</text>"#,
                py1 + 5.0,
                py1 + 18.0
            );
        }
        for t in axis_ticks(axes.y.0, axes.y.1, self.log_y) {
            let y = axes.row(t);
            let label = if self.log_y {
                format!("1e{}", (t * 100.0).round() / 100.0)
            } else {
                format!("{}", (t * 1e6).round() / 1e6)
            };
            let _ = write!(
                out,
                r#"<line x1="{:.1}" y1="{y:.1}" x2="{px0}" y2="{y:.1}" stroke="black"/><text x="{:.1}" y="{:.1}" text-anchor="end">{label}</text>"#,
                px0 - 5.0,
                px0 - 8.0,
                y + 4.0
            );
        }
    }

    /// The x label under the plot and the y label turned along the left edge.
    fn write_axis_labels(&self, out: &mut String) {
        let (px0, px1, py0, py1) = PLOT;
        let _ = write!(
            out,
            r#"<text x="{:.1}" y="{:.1}" text-anchor="middle">{}</text>"#,
            (px0 + px1) / 2.0,
            H - 12.0,
            escape(&self.x_label)
        );
        let _ = write!(
            out,
            r#"<text x="16" y="{:.1}" text-anchor="middle" transform="rotate(-90 16 {:.1})">{}</text>"#,
            (py0 + py1) / 2.0,
            (py0 + py1) / 2.0,
            escape(&self.y_label)
        );
    }

    /// Each series' line through its shown points (unless markers only) and a marker on every
    /// point, or on every k-th so that about 25 are drawn.
    fn write_series(&self, out: &mut String, axes: &Axes) {
        for s in &self.series {
            let visible: Vec<(f64, f64)> =
                s.points.iter().copied().filter(|p| self.shows(p)).collect();
            if !s.markers_only && visible.len() > 1 {
                let d: Vec<String> = visible
                    .iter()
                    .enumerate()
                    .map(|(k, p)| {
                        format!(
                            "{}{:.1},{:.1}",
                            if k == 0 { "M" } else { "L" },
                            axes.sx(p.0),
                            axes.sy(p.1)
                        )
                    })
                    .collect();
                let _ = write!(
                    out,
                    r#"<path d="{}" fill="none" stroke="{}" stroke-width="1.8" stroke-dasharray="{}"/>"#,
                    d.join(" "),
                    s.style.colour,
                    s.style.dash
                );
            }
            let every = (visible.len() / 25).max(1);
            let style = drawn_style(s);
            for p in visible.iter().step_by(every) {
                marker(out, axes.sx(p.0), axes.sy(p.1), style);
            }
        }
    }

    /// The legend, to the right of the plot: each labelled series' line sample and marker.
    fn write_legend(&self, out: &mut String) {
        let (_, px1, py0, _) = PLOT;
        for (k, s) in self
            .series
            .iter()
            .filter(|s| !s.label.is_empty())
            .enumerate()
        {
            let y = py0 + 16.0 + 18.0 * k as f64;
            let x = px1 + 12.0;
            if !s.markers_only {
                let _ = write!(
                    out,
                    r#"<line x1="{x}" y1="{y}" x2="{}" y2="{y}" stroke="{}" stroke-width="1.8" stroke-dasharray="{}"/>"#,
                    x + 34.0,
                    s.style.colour,
                    s.style.dash
                );
            }
            marker(out, x + 17.0, y, drawn_style(s));
            let _ = write!(
                out,
                r#"<text x="{}" y="{}">{}</text>"#,
                x + 40.0,
                y + 4.0,
                escape(&s.label)
            );
        }
    }
}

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
            r#"<svg xmlns="http://www.w3.org/2000/svg" width="{total_w:.0}" height="{total_h:.0}" font-family="DejaVu Sans, sans-serif" font-size="12"><rect width="100%" height="100%" fill="white"/>"#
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

fn escape(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
}
