//! The Rycroft et al. 2010 cases that `cargo bench --bench spot` and `examples/spot_speed.rs`
//! both time, the spot move and the relaxation after it, defined once so that the two time
//! the same thing: the packing, the silo and 4096 spot centres in its bulk with their moves.

use crate::models::spot::{Packing, RelaxConfig, Relaxation, SpotConfig, SpotState};
use crate::models::void::lattice::LatticeKind;
use crate::rng;
use crate::silo::{Orifice, Silo};
use rand::RngExt;

/// A state to move spots in and the centres and moves (d) to move them by.
pub struct RycroftCase {
    /// The packing, set up from stream (0, 0, 0).
    pub state: SpotState,
    /// 4096 spot centres in the bulk and a discrete-walk move each (d), from stream (1, 0, 0).
    pub moves: Vec<([f64; 3], [f64; 3])>,
}

/// The spot move: an FCC packing in a 50 x 8 x 60 d slot silo, no relaxation.
pub fn move_case() -> RycroftCase {
    let config = SpotConfig::rycroft_2010(
        "rycroft",
        Packing::Lattice(LatticeKind::Fcc001),
        RelaxConfig::OFF,
    );
    case(config, 50.0, 60.0)
}

/// The relaxation: a random packing in a 30 x 8 x 40 d slot silo, relaxed after every move.
pub fn relaxation_case() -> RycroftCase {
    let relax = RelaxConfig {
        when: Relaxation::Every,
        push: 0.8,
    };
    case(
        SpotConfig::rycroft_2010("rycroft", Packing::Random, relax),
        30.0,
        40.0,
    )
}

/// Move `d` (d) of the `k`-th call over a list of `n` moves, reversed on every other pass
/// through the list, so that each centre moves back and forth and the packing keeps its
/// density over millions of calls. (Alternating by the parity of `k` over a list of even
/// length moved every centre the same way on every pass, and the packing drifted from 104 to
/// 54 particles per spot over 4 M moves.)
pub fn signed(d: [f64; 3], k: usize, n: usize) -> [f64; 3] {
    let sign = if (k / n).is_multiple_of(2) { 1.0 } else { -1.0 };
    d.map(|v| sign * v)
}

/// `config`'s packing in a slot silo `width` x 8 x `height` d with an 8 d slot, and 4096
/// spot centres in its bulk with discrete-walk moves.
fn case(config: SpotConfig, width: f64, height: f64) -> RycroftCase {
    let silo = Silo::new(
        width,
        Some(8.0),
        height,
        Orifice::Slot {
            center_x: width / 2.0,
            half_width: 4.0,
        },
    )
    .expect("a valid silo");
    let state = SpotState::new(config, &silo, None, &mut rng::stream(0, 0, 0))
        .expect("Rycroft's spot fits the silo");
    let rng = &mut rng::stream(1, 0, 0);
    let moves = (0..4096)
        .map(|_| {
            let c = [
                5.0 + (width - 10.0) * rng.random::<f64>(),
                4.0,
                10.0 + (height - 20.0) * rng.random::<f64>(),
            ];
            let s = |r: &mut rng::SimRng| if r.random::<bool>() { 0.676 } else { -0.676 };
            (c, [s(rng), s(rng), 0.1])
        })
        .collect();
    RycroftCase { state, moves }
}
