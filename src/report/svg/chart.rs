//! Line and marker charts with labelled axes (linear or logarithmic) and a legend.

use super::{Style, escape};
use std::fmt::Write;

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
    /// A scatter: every marker of a markers-only series is drawn (each point is a datum),
    /// not about 25 of them.
    pub scatter: bool,
}

/// Page width (pixels).
const W: f64 = 900.0;
/// Page height (pixels).
const H: f64 = 420.0;
/// Margin left of the plot (pixels), for the y ticks and label.
const LEFT: f64 = 70.0;
/// Margin right of the plot (pixels), for the legend.
const RIGHT: f64 = 280.0;
/// Margin above the plot (pixels), for the title.
const TOP: f64 = 40.0;
/// Margin below the plot (pixels), for the x ticks and label.
const BOTTOM: f64 = 55.0;

/// Tick values between `lo` and `hi`, a step apart: the first of 1, 2, 5 or 10 times a power of
/// ten that crosses the span in at most 6 steps (a tick within 1e-12 of the span of 0 is 0).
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

/// Draws `style`'s marker centred at `(x, y)` (pixels); marker 0 draws nothing.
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
        5 => write!(
            out,
            r#"<path d="M{x:.1},{:.1} L{:.1},{y:.1} L{x:.1},{:.1} L{:.1},{y:.1} Z" fill="{c}"/>"#,
            y - 4.5,
            x + 4.5,
            y + 4.5,
            x - 4.5
        ),
        6 => write!(
            out,
            r#"<path d="M{:.1},{y:.1} L{:.1},{y:.1} M{x:.1},{:.1} L{x:.1},{:.1}" stroke="{c}" stroke-width="2"/>"#,
            x - 5.0,
            x + 5.0,
            y - 5.0,
            y + 5.0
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
        let mut out = String::new();
        let _ = write!(
            out,
            r#"<svg xmlns="http://www.w3.org/2000/svg" width="{W}" height="{H}" viewBox="0 0 {W} {H}" font-family="DejaVu Sans, sans-serif" font-size="12">"#
        );
        self.write_body(&mut out);
        out.push_str("</svg>\n");
        out
    }

    /// Everything inside the document: page, title, axes, series and legend.
    fn write_body(&self, out: &mut String) {
        let axes = Axes::of(self);
        self.write_frame(out);
        self.write_ticks(out, &axes);
        self.write_axis_labels(out);
        self.write_series(out, &axes);
        self.write_legend(out);
    }

    /// Whether point `p` can be drawn: finite, and positive on a log axis.
    fn shows(&self, p: &(f64, f64)) -> bool {
        p.0.is_finite()
            && p.1.is_finite()
            && (!self.log_x || p.0 > 0.0)
            && (!self.log_y || p.1 > 0.0)
    }

    /// The white page, the title and the plot's outline.
    fn write_frame(&self, out: &mut String) {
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
    /// point, or on every k-th so that about 25 are drawn (a scatter's markers-only series
    /// show every point).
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
            let every = if s.markers_only && self.scatter {
                1
            } else {
                (visible.len() / 25).max(1)
            };
            let style = drawn_style(s);
            for p in visible.iter().step_by(every) {
                marker(out, axes.sx(p.0), axes.sy(p.1), style);
            }
        }
    }

    /// The legend, in the margin right of the plot (so it never covers data): each labelled
    /// series' line sample and marker, closer together when there are many.
    fn write_legend(&self, out: &mut String) {
        let (_, px1, py0, py1) = PLOT;
        let labelled = self.series.iter().filter(|s| !s.label.is_empty()).count();
        let spacing = ((py1 - py0 - 16.0) / labelled.max(1) as f64).min(18.0);
        for (k, s) in self
            .series
            .iter()
            .filter(|s| !s.label.is_empty())
            .enumerate()
        {
            let y = py0 + 16.0 + spacing * k as f64;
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

/// `charts` one above the other in one document under `title`: small multiples, for series
/// that differ by orders of magnitude and would be squashed on one axis.
pub fn stacked(title: &str, charts: &[Chart]) -> String {
    let head = 30.0;
    let height = head + H * charts.len() as f64;
    let mut out = String::new();
    let _ = write!(
        out,
        r#"<svg xmlns="http://www.w3.org/2000/svg" width="{W}" height="{height}" viewBox="0 0 {W} {height}" font-family="DejaVu Sans, sans-serif" font-size="12"><rect width="{W}" height="{height}" fill="white"/><text x="{:.1}" y="20" text-anchor="middle" font-size="15">{}</text>"#,
        W / 2.0,
        escape(title)
    );
    for (k, chart) in charts.iter().enumerate() {
        let _ = write!(
            out,
            r#"<g transform="translate(0,{:.1})">"#,
            head + H * k as f64
        );
        chart.write_body(&mut out);
        out.push_str("</g>");
    }
    out.push_str("</svg>\n");
    out
}
