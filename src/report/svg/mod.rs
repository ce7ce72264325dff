//! Minimal SVG charts: line/marker plots with labelled axes and a legend, and scatter panels.
//!
//! Styles differ by dash pattern and marker shape as well as colour, so models stay apart on
//! a grey-scale print: [`STYLES`] holds 30 with no two alike in dash and marker.
//!
//! The line charts ([`Chart`]) are in `chart.rs`, the silo panels (layers, heat maps) in
//! `panels.rs`; their items are re-exported here.

mod chart;
mod panels;

pub use chart::{Chart, Series, stacked};
pub use panels::{HeatPanel, Panel, heat_panels, layer_panels};

/// How a series is drawn.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Style {
    /// Stroke colour.
    pub colour: &'static str,
    /// SVG dash array ("" for solid).
    pub dash: &'static str,
    /// Marker: 0 none, 1 open circle, 2 filled square, 3 open triangle, 4 cross, 5 filled
    /// diamond, 6 plus (kept for marks that are not series of their own, like a Pareto front).
    pub marker: u8,
}

/// Colours of the styles: the usual qualitative palette, black first.
const COLOURS: [&str; 8] = [
    "#000000", "#d62728", "#1f77b4", "#2ca02c", "#9467bd", "#8c564b", "#ff7f0e", "#17becf",
];

/// Dash patterns of the styles, solid first.
const DASHES: [&str; 6] = ["", "8,4", "2,3", "10,3,2,3", "4,4", "12,3,2,3,2,3"];

/// Markers of the styles (see [`Style::marker`]); 6 is left out on purpose.
const MARKERS: [u8; 5] = [1, 2, 3, 4, 5];

/// How many distinct styles there are: within this many, no two share their dash and marker
/// (6 and 5 are coprime), so series stay apart on a grey-scale print where colour is lost.
pub const STYLE_COUNT: usize = DASHES.len() * MARKERS.len();

/// Style `k` (k < [`STYLE_COUNT`]): colour, dash and marker each cycle with their own period.
const fn nth_style(k: usize) -> Style {
    Style {
        colour: COLOURS[k % COLOURS.len()],
        dash: DASHES[k % DASHES.len()],
        marker: MARKERS[k % MARKERS.len()],
    }
}

/// The styles in order of use: every one has a colour, a dash pattern and a marker, and no two
/// share their (dash, marker) pair, let alone all three.
pub const STYLES: [Style; STYLE_COUNT] = {
    let mut styles = [nth_style(0); STYLE_COUNT];
    let mut k = 1;
    while k < STYLE_COUNT {
        styles[k] = nth_style(k);
        k += 1;
    }
    styles
};

/// `s` with `&`, `<` and `>` escaped for SVG text.
fn escape(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn no_two_styles_alike_even_without_colour() {
        for (i, a) in STYLES.iter().enumerate() {
            assert!(
                a.marker > 0 && a.marker != 6,
                "style {i} has no series marker"
            );
            for (j, b) in STYLES.iter().enumerate().skip(i + 1) {
                assert!(
                    (a.dash, a.marker) != (b.dash, b.marker),
                    "styles {i} and {j} alike in grey scale"
                );
            }
        }
    }
}
