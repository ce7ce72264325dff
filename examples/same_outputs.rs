//! Whether two output folders hold the same files, byte for byte apart from the measured
//! timing that `siloflow::compare::timing` lists (masked in text files; every other file,
//! PNGs included, compared whole):
//!
//!     cargo run --release --example same_outputs -- out/one/diffusion/compare out/many/diffusion/compare
//!
//! prints `same: N files` and exits 0, or one line per difference and exits 1 (2 when a
//! folder cannot be read). `tools/slurm/check.sh` uses it on a merged and a single run.

use siloflow::compare::timing;
use std::path::Path;

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let (Some(a), Some(b)) = (args.get(1), args.get(2)) else {
        eprintln!("usage: same_outputs DIR_A DIR_B");
        std::process::exit(2);
    };
    match timing::differences(Path::new(a), Path::new(b)) {
        Ok((diffs, compared)) if diffs.is_empty() => {
            println!("same: {compared} files (timing masked in text files)");
        }
        Ok((diffs, _)) => {
            for d in diffs {
                println!("{d}");
            }
            std::process::exit(1);
        }
        Err(e) => {
            eprintln!("same_outputs: {e}");
            std::process::exit(2);
        }
    }
}
