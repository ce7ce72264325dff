//! Writing results a person reads: SVG charts ([`svg`]) and their PNG copies ([`png`]).

pub mod png;
pub mod svg;
