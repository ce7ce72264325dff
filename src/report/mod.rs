//! Writing results a person reads: SVG charts ([`svg`]).

pub mod svg;
