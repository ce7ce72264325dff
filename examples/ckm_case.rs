//! One run of the CKM benchmark case (W = 40 d, b = 1.3 d, 6 d slot or 6 x 6 d orifice,
//! exact start at z = 1 d, relative L2 at z = 40 d; `src/check/ckm.rs`) for side-by-side
//! timing against peers (`benches/peers/run.sh`).
//!
//! `cargo run --release --example ckm_case -- METHOD DIM CELLS K [REPEATS]`: METHOD is
//! `crank-nicolson` (2D; ADI in 3D) or `compact-4`, DIM 2 or 3, CELLS across (and through),
//! z-steps of K dx. Prints `error seconds` on one line: the error and the median wall time of
//! REPEATS runs (default 5), each including the exact start data, as the peers' figures do.

use siloflow::check::ckm::{
    Z_END, case_grid, case_profile, exact_on, relative_l2, run_case, run_compact,
};
use siloflow::models::ckm::fd::FdMethod;
use std::time::Instant;

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let usage = "usage: ckm_case METHOD DIM CELLS K [REPEATS]";
    let method = args.first().expect(usage).clone();
    let three_d = args.get(1).expect(usage) == "3";
    let n: usize = args.get(2).expect(usage).parse().expect(usage);
    let k: f64 = args.get(3).expect(usage).parse().expect(usage);
    let repeats: usize = args.get(4).map_or(5, |r| r.parse().expect(usage));
    let grid = case_grid(n, three_d);
    let dz = k * grid.dx;
    let run = || match method.as_str() {
        "compact-4" => run_compact(grid, dz).0,
        "crank-nicolson" => {
            let fd = if three_d {
                FdMethod::Adi
            } else {
                FdMethod::CrankNicolson
            };
            run_case(fd, grid, dz).0
        }
        other => panic!("unknown method {other:?}: crank-nicolson or compact-4"),
    };
    let mut times = Vec::new();
    let mut v = Vec::new();
    for _ in 0..repeats.max(1) {
        let t = Instant::now();
        v = std::hint::black_box(run());
        times.push(t.elapsed().as_secs_f64());
    }
    times.sort_by(f64::total_cmp);
    let error = relative_l2(&v, &exact_on(grid, &case_profile(three_d), Z_END));
    println!("{error:.4e} {:.6e}", times[times.len() / 2]);
}
