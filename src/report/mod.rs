//! Writing results a person reads: SVG charts ([`svg`]), their PNG copies ([`png`]) and
//! numbers formatted for reading ([`number`]).

pub mod number;
pub mod png;
pub mod svg;
