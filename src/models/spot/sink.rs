//! What sees a spot step's particle moves: [`ShiftSink`] (offered every move, asked first
//! which heights it wants), [`SplitSink`] (taken in parts, one per batch of a striped step,
//! in a fixed order), and the plain sinks [`EveryMove`] and [`MoveList`].

/// What sees the particle moves of a spot step: each move is offered to
/// [`ShiftSink::record`], except those of a spot shift whose every move a sink has said it
/// does not want ([`ShiftSink::wants`], asked once per shift with a sound bound on the
/// heights of its moves' midpoints). [`EveryMove`] makes a sink of an `FnMut(id, from, to)`.
pub trait ShiftSink {
    /// Whether moves whose midpoints `(from.z + to.z) * 0.5` lie in `lo..=hi` (d) may be
    /// wanted; `false` lets the shift skip [`ShiftSink::record`] for all of them. Asked once
    /// before each shift's moves are offered (a sink may keep what it learns for them).
    #[inline(always)]
    fn wants(&mut self, _lo: f64, _hi: f64) -> bool {
        true
    }
    /// Particle `id` moved from `from` to `to` (d): a move whose midpoint lies within the
    /// heights last asked about by [`ShiftSink::wants`].
    fn record(&mut self, id: u32, from: [f64; 3], to: [f64; 3]);
}

/// A sink that wants every move and hands it to the closure `(id, from, to)`.
pub struct EveryMove<F>(pub F);

impl<F: FnMut(u32, [f64; 3], [f64; 3])> ShiftSink for EveryMove<F> {
    #[inline(always)]
    fn record(&mut self, id: u32, from: [f64; 3], to: [f64; 3]) {
        (self.0)(id, from, to)
    }
}

/// A sink whose moves can be gathered in parts, one per batch of a striped step
/// (`SpotState::step_striped`), and taken back in a fixed order, so that what it sees does not
/// depend on the number of threads.
pub trait SplitSink: ShiftSink {
    /// A sink for one batch's moves.
    type Part: ShiftSink + Send;
    /// An empty part that wants what this sink wants.
    fn part(&self) -> Self::Part;
    /// Takes in a part's moves, after those taken before.
    fn absorb(&mut self, part: Self::Part);
}

/// The moves `(id, from, to)` (d) of one batch, kept in order.
#[derive(Debug, Default)]
pub struct MoveList(pub Vec<(u32, [f64; 3], [f64; 3])>);

impl ShiftSink for MoveList {
    #[inline(always)]
    fn record(&mut self, id: u32, from: [f64; 3], to: [f64; 3]) {
        self.0.push((id, from, to));
    }
}

impl<F: FnMut(u32, [f64; 3], [f64; 3])> SplitSink for EveryMove<F> {
    type Part = MoveList;
    fn part(&self) -> MoveList {
        MoveList::default()
    }
    fn absorb(&mut self, part: MoveList) {
        for (id, from, to) in part.0 {
            (self.0)(id, from, to);
        }
    }
}
