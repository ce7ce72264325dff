//! Derives a shipped scene's bands from several seeds (see `siloflow::compare::bands`):
//!
//!     cargo run --release --example bands -- comparisons/thesis-2d.toml 8
//!
//! runs the comparison at seeds 1..=8 and prints, per band, the values, their mean and spread
//! and the interval a new seed's value leaves with probability one in a million.

use siloflow::Scene;
use siloflow::compare::bands;
use std::path::Path;

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let (Some(path), Some(count)) = (args.get(1), args.get(2).and_then(|n| n.parse::<u64>().ok()))
    else {
        eprintln!("usage: bands SCENE SEEDS");
        std::process::exit(2);
    };
    let scene = match Scene::load(Path::new(path)) {
        Ok(s) => s,
        Err(e) => {
            eprintln!("bands: {e}");
            std::process::exit(2);
        }
    };
    let seeds: Vec<u64> = (1..=count).collect();
    match bands::derive(&scene, &seeds, 0, 1e-6) {
        Ok(rows) => print!("{}", bands::table(&rows, 1e-6)),
        Err(e) => {
            eprintln!("bands: {e}");
            std::process::exit(1);
        }
    }
}
