//! Minimal SVG charts: line/marker plots with labelled axes and a legend, and scatter panels.
//!
//! Styles differ by dash pattern and marker shape as well as colour, so models stay apart on
//! a grey-scale print.
//!
//! The line charts ([`Chart`]) are in `chart.rs`, the silo panels (layers, heat maps) in
//! `panels.rs`; their items are re-exported here.

mod chart;
mod panels;

pub use chart::{Chart, Series};
pub use panels::{HeatPanel, Panel, heat_panels, layer_panels};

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

/// `s` with `&`, `<` and `>` escaped for SVG text.
fn escape(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
}
