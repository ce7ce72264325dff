//! LAMMPS and LIGGGHTS text dumps (`dump custom`), read snapshot by snapshot.
//!
//! A snapshot is `ITEM: TIMESTEP`, `ITEM: NUMBER OF ATOMS`, `ITEM: BOX BOUNDS` (with its
//! periodicity flags, orthogonal or triclinic), and `ITEM: ATOMS` naming its columns in any
//! order: `id` (required), `type`, positions as `x y z`, scaled `xs ys zs` or unwrapped
//! `xu yu zu` (wrapped positions are unwrapped with `ix iy iz` when those are present),
//! velocities `vx vy vz`, and `radius` or `diameter`. Files may be plain or gzipped (detected
//! by their first bytes, concatenated members included), hold many snapshots, or be one of a
//! glob's files (`dump.*.gz`, taken in natural order: `dump.9` before `dump.10`). Only one
//! snapshot is held at a time, so a dump of 10^7 lines is streamed in bounded memory. A
//! malformed file is one error naming the file, the line, the snapshot and the problem, of
//! bounded length (text quoted from the file is cut to [`QUOTE`] characters).
//!
//! What a dump is held to, snapshot by snapshot (and [`check`] holds every snapshot of a
//! dump to it in one streaming pass before any work starts):
//! - lines of at most [`MAX_LINE`] bytes, refused as soon as one is longer (a file without
//!   newlines is never read whole);
//! - `NUMBER OF ATOMS` a whole number no larger than the atom lines the rest of the file can
//!   hold (a line of `c` columns takes at least `2c` bytes; a gzipped file's text is at most
//!   [`GZIP_RATIO`] times its size), checked before anything is allocated;
//! - box bounds finite with `lo <= hi`;
//! - every atom value finite, ids whole numbers from 0 to 2^53, radii not negative, and each
//!   position inside the box along its walled axes (and along periodic axes when the
//!   coordinates are wrapped), widened on each side by [`BOX_SLACK`] of the box's longest
//!   side: a DEM writes atoms a little past a periodic boundary between re-neighbourings
//!   (up to half its neighbour skin), never far, and the check is there to catch the far
//!   (a position of 1e13 or 1e300), not to hold atoms to the box exactly;
//! - timesteps strictly increasing, across the files of a glob too (so no snapshot twice).

use crate::error::{Error, InvalidField, Result};
use flate2::read::MultiGzDecoder;

mod files;
pub use files::files;
#[cfg(test)]
use files::{matches, natural_key};

/// The longest line read (bytes): a text dump's lines are a few hundred bytes.
pub const MAX_LINE: usize = 64 * 1024;

/// The most text a gzipped file can expand to per byte (deflate's limit is about 1032:1).
pub const GZIP_RATIO: u64 = 1032;

/// How far past the box a position may lie, as a fraction of the box's longest side.
pub const BOX_SLACK: f64 = 0.05;

/// The most characters of a file's text quoted in an error.
pub const QUOTE: usize = 40;

/// `text` quoted for an error message: at most [`QUOTE`] characters, then `...`.
fn quote(text: &str) -> String {
    if text.chars().count() <= QUOTE {
        format!("{text:?}")
    } else {
        let cut: String = text.chars().take(QUOTE).collect();
        format!("{cut:?}...")
    }
}
use std::fs::File;
use std::io::{BufRead, BufReader, Read};
use std::path::{Path, PathBuf};

/// One snapshot of a dump.
#[derive(Debug, Clone, PartialEq)]
pub struct Snapshot {
    /// The timestep (integration steps).
    pub timestep: u64,
    /// Box bounds `[lo, hi]` per axis (dump length units).
    pub bounds: [[f64; 2]; 3],
    /// Whether each axis is periodic (`pp`).
    pub periodic: [bool; 3],
    /// Atom ids, in file order.
    pub id: Vec<u64>,
    /// Atom types, when dumped.
    pub kind: Option<Vec<u32>>,
    /// Positions, unwrapped where the dump allows (length units).
    pub position: Vec<[f64; 3]>,
    /// Velocities, when dumped (length units per time unit).
    pub velocity: Option<Vec<[f64; 3]>>,
    /// Radii, when dumped as `radius` or `diameter` (length units).
    pub radius: Option<Vec<f64>>,
}

/// How positions are given in the `ATOMS` columns.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Coordinates {
    Wrapped,
    Scaled,
    Unwrapped,
}

/// Column indices of an `ITEM: ATOMS` header.
#[derive(Debug, Clone, PartialEq)]
struct Columns {
    count: usize,
    id: usize,
    kind: Option<usize>,
    position: [usize; 3],
    coordinates: Coordinates,
    image: Option<[usize; 3]>,
    velocity: Option<[usize; 3]>,
    radius: Option<(usize, f64)>,
}

impl Columns {
    fn parse(names: &[&str]) -> std::result::Result<Self, String> {
        let find = |n: &str| names.iter().position(|c| *c == n);
        let triple = |a: &str, b: &str, c: &str| Some([find(a)?, find(b)?, find(c)?]);
        let id = find("id").ok_or("the ATOMS columns have no id")?;
        let (position, coordinates) = if let Some(p) = triple("xu", "yu", "zu") {
            (p, Coordinates::Unwrapped)
        } else if let Some(p) = triple("x", "y", "z") {
            (p, Coordinates::Wrapped)
        } else if let Some(p) = triple("xs", "ys", "zs") {
            (p, Coordinates::Scaled)
        } else {
            return Err("the ATOMS columns have no positions (x y z, xs ys zs or xu yu zu)".into());
        };
        let radius = match (find("radius"), find("diameter")) {
            (Some(r), _) => Some((r, 1.0)),
            (None, Some(d)) => Some((d, 0.5)),
            (None, None) => None,
        };
        Ok(Columns {
            count: names.len(),
            id,
            kind: find("type"),
            position,
            coordinates,
            image: triple("ix", "iy", "iz"),
            velocity: triple("vx", "vy", "vz"),
            radius,
        })
    }
}

/// Reads one dump file's snapshots in order.
pub struct DumpReader {
    path: PathBuf,
    lines: Box<dyn BufRead + Send>,
    line: usize,
    buffer: Vec<u8>,
    /// Bytes of text read so far.
    consumed: u64,
    /// The most bytes of text the file can hold: its size, or [`GZIP_RATIO`] times it.
    capacity: u64,
    /// Snapshots begun so far (the current one's number, from 1), counted over the dump's
    /// earlier files too when read through [`Snapshots`].
    snapshot: usize,
    /// The current snapshot's timestep, once read.
    timestep: Option<u64>,
    /// Whether a snapshot has begun (its first line read) and not yet ended.
    within: bool,
}

/// Opens `path`, plain or gzipped; with the most bytes of text it can hold.
fn open(path: &Path) -> Result<(Box<dyn BufRead + Send>, u64)> {
    let mut file = File::open(path).map_err(|e| Error::io(path, e))?;
    let size = file.metadata().map_err(|e| Error::io(path, e))?.len();
    let mut magic = [0u8; 2];
    let n = file.read(&mut magic).map_err(|e| Error::io(path, e))?;
    let file = File::open(path).map_err(|e| Error::io(path, e))?;
    Ok(if n == 2 && magic == [0x1f, 0x8b] {
        (
            Box::new(BufReader::new(MultiGzDecoder::new(file))),
            size.saturating_mul(GZIP_RATIO),
        )
    } else {
        (Box::new(BufReader::new(file)), size)
    })
}

impl DumpReader {
    /// A reader of the dump file `path`.
    pub fn open(path: &Path) -> Result<Self> {
        let (lines, capacity) = open(path)?;
        Ok(Self {
            path: path.to_path_buf(),
            lines,
            line: 0,
            buffer: Vec::new(),
            consumed: 0,
            capacity,
            snapshot: 0,
            timestep: None,
            within: false,
        })
    }

    /// The file being read.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// An error at line `line`: the file and line, then the snapshot it is in.
    fn bad_at(&self, line: usize, problem: impl Into<String>) -> Error {
        let problem = problem.into();
        let within = match (self.within, self.timestep) {
            (false, _) => String::new(),
            (true, Some(t)) => format!("snapshot {} (timestep {t}): ", self.snapshot),
            (true, None) => format!("snapshot {}: ", self.snapshot),
        };
        Error::Invalid(InvalidField::new(
            format!("{}:{line}", self.path.display()),
            format!("{within}{problem}"),
        ))
    }

    fn bad(&self, problem: impl Into<String>) -> Error {
        self.bad_at(self.line, problem)
    }

    /// The next line without its end, or none at the end of the file. A line longer than
    /// [`MAX_LINE`] is refused once that much of it is read, not read whole.
    fn next_line(&mut self) -> Result<Option<&str>> {
        self.buffer.clear();
        loop {
            let chunk = match self.lines.fill_buf() {
                Ok(c) => c,
                Err(e) if e.kind() == std::io::ErrorKind::Interrupted => continue,
                Err(e) => {
                    let problem = format!("unreadable: {}", quote(&e.to_string()));
                    return Err(self.bad_at(self.line + 1, problem));
                }
            };
            if chunk.is_empty() {
                break;
            }
            let (take, done) = match chunk.iter().position(|&b| b == b'\n') {
                Some(i) => (i + 1, true),
                None => (chunk.len(), false),
            };
            if self.buffer.len() + take > MAX_LINE + 1 {
                return Err(self.bad_at(
                    self.line + 1,
                    format!(
                        "the line is longer than {MAX_LINE} bytes: not a text dump, or a damaged one"
                    ),
                ));
            }
            self.buffer.extend_from_slice(&chunk[..take]);
            self.lines.consume(take);
            self.consumed += take as u64;
            if done {
                break;
            }
        }
        if self.buffer.is_empty() {
            return Ok(None);
        }
        self.line += 1;
        match std::str::from_utf8(&self.buffer) {
            Ok(text) => Ok(Some(text.trim_end())),
            Err(_) => {
                Err(self.bad("the line is not text (UTF-8): not a text dump, or a damaged one"))
            }
        }
    }

    fn expect_line(&mut self, what: &str) -> Result<String> {
        match self.next_line()? {
            Some(l) => Ok(l.to_string()),
            None => Err(self.bad_at(
                self.line + 1,
                format!("the file ends where {what} should be"),
            )),
        }
    }

    fn expect_item(&mut self, item: &str) -> Result<String> {
        let line = self.expect_line(&format!("ITEM: {item}"))?;
        match line.strip_prefix("ITEM: ") {
            Some(rest) if rest.starts_with(item) => Ok(rest[item.len()..].trim().to_string()),
            _ => Err(self.bad(format!("expected ITEM: {item}, found {}", quote(&line)))),
        }
    }

    fn number<T: std::str::FromStr>(&self, text: &str, what: &str) -> Result<T> {
        text.trim()
            .parse()
            .map_err(|_| self.bad(format!("{what} must be a number (got {})", quote(text))))
    }

    /// The next snapshot, or none at the end of the file.
    pub fn next_snapshot(&mut self) -> Result<Option<Snapshot>> {
        self.read_snapshot(true)
    }

    /// The next snapshot, checked in full; with `keep` false its atoms are checked and
    /// dropped (the snapshot comes back with its header and no atoms), so a whole dump can be
    /// checked in the memory of one line.
    fn read_snapshot(&mut self, keep: bool) -> Result<Option<Snapshot>> {
        self.within = false;
        let first = loop {
            match self.next_line()? {
                None => return Ok(None),
                Some(l) if l.trim().is_empty() => continue,
                Some(l) => break l.to_string(),
            }
        };
        self.snapshot += 1;
        self.within = true;
        self.timestep = None;
        if first != "ITEM: TIMESTEP" {
            return Err(self.bad(format!("expected ITEM: TIMESTEP, found {}", quote(&first))));
        }
        let timestep = self.expect_line("the timestep")?;
        let timestep: u64 = self.number(&timestep, "the timestep")?;
        self.timestep = Some(timestep);
        self.expect_item("NUMBER OF ATOMS")?;
        let count = self.expect_line("the number of atoms")?;
        let count_line = self.line;
        let count: u64 = count.trim().parse().map_err(|_| {
            self.bad(format!(
                "the number of atoms must be a whole number (got {})",
                quote(&count)
            ))
        })?;
        let (bounds, periodic) = self.box_bounds()?;
        let header = self.expect_item("ATOMS")?;
        let names: Vec<&str> = header.split_whitespace().collect();
        let columns = Columns::parse(&names).map_err(|p| self.bad(p))?;
        // Before anything is allocated: the rest of the file must have room for the atoms.
        let per_line = 2 * columns.count as u64;
        let room = self.capacity.saturating_sub(self.consumed) / per_line;
        if count > room {
            return Err(self.bad_at(
                count_line,
                format!(
                    "NUMBER OF ATOMS is {count}, but the rest of the file holds at most {room} atom lines of {} columns",
                    columns.count
                ),
            ));
        }
        self.atoms(timestep, count as usize, bounds, periodic, &columns, keep)
            .map(Some)
    }

    fn box_bounds(&mut self) -> Result<([[f64; 2]; 3], [bool; 3])> {
        let flags = self.expect_item("BOX BOUNDS")?;
        let words: Vec<&str> = flags.split_whitespace().collect();
        // Triclinic boxes name their tilt factors first and give them as a third number.
        let triclinic = words.first() == Some(&"xy");
        let boundary: Vec<&str> = words.iter().rev().take(3).rev().copied().collect();
        if boundary.len() != 3 {
            return Err(self.bad(format!(
                "BOX BOUNDS needs three boundary flags such as pp pp ff (got {})",
                quote(&flags)
            )));
        }
        let periodic = [0, 1, 2].map(|k| boundary[k] == "pp");
        let mut bounds = [[0.0f64; 2]; 3];
        for b in &mut bounds {
            let line = self.expect_line("a box bound")?;
            let v: Vec<&str> = line.split_whitespace().collect();
            if v.len() != if triclinic { 3 } else { 2 } {
                return Err(self.bad(format!(
                    "a box bound needs lo and hi (got {})",
                    quote(&line)
                )));
            }
            *b = [
                self.number(v[0], "a box bound")?,
                self.number(v[1], "a box bound")?,
            ];
            if !(b[0].is_finite() && b[1].is_finite() && b[0] <= b[1]) {
                return Err(self.bad(format!(
                    "a box bound needs finite lo <= hi (got {} {})",
                    b[0], b[1]
                )));
            }
        }
        Ok((bounds, periodic))
    }

    #[allow(clippy::too_many_arguments)]
    fn atoms(
        &mut self,
        timestep: u64,
        count: usize,
        bounds: [[f64; 2]; 3],
        periodic: [bool; 3],
        c: &Columns,
        keep: bool,
    ) -> Result<Snapshot> {
        // The count is bounded by the file's size, but a gzipped file's bound is loose:
        // vectors start small and grow with the atoms actually read.
        let reserve = if keep { count.min(1 << 16) } else { 0 };
        let mut s = Snapshot {
            timestep,
            bounds,
            periodic,
            id: Vec::with_capacity(reserve),
            kind: c.kind.map(|_| Vec::with_capacity(reserve)),
            position: Vec::with_capacity(reserve),
            velocity: c.velocity.map(|_| Vec::with_capacity(reserve)),
            radius: c.radius.map(|_| Vec::with_capacity(reserve)),
        };
        let length = [0, 1, 2].map(|k| bounds[k][1] - bounds[k][0]);
        // Where a position may lie along each axis: the box and its slack, except along a
        // periodic axis whose positions are unwrapped (any image of the box).
        let checked = [0, 1, 2].map(|k| {
            !periodic[k] || (c.image.is_none() && c.coordinates != Coordinates::Unwrapped)
        });
        // The longest side's share on every axis: a thin periodic slab's skin is no thinner.
        let slack = BOX_SLACK * length.iter().copied().fold(0.0, f64::max);
        let limits = [0, 1, 2].map(|k| [bounds[k][0] - slack, bounds[k][1] + slack]);
        let axes = ["x", "y", "z"];
        let mut values = Vec::with_capacity(c.count);
        for _ in 0..count {
            let line = self.expect_line("an atom")?;
            values.clear();
            for word in line.split_whitespace() {
                let v = word.parse::<f64>().map_err(|_| {
                    self.bad(format!("atom values must be numbers (got {})", quote(word)))
                })?;
                if !v.is_finite() {
                    return Err(
                        self.bad(format!("atom values must be finite (got {})", quote(word)))
                    );
                }
                values.push(v);
                if values.len() > c.count {
                    break;
                }
            }
            if values.len() != c.count {
                return Err(self.bad(format!(
                    "an atom needs {} values, one per ATOMS column (got {}{})",
                    c.count,
                    values.len(),
                    if values.len() > c.count {
                        " or more"
                    } else {
                        ""
                    }
                )));
            }
            let id = values[c.id];
            // Whole numbers an f64 holds exactly: the ids stay distinct.
            if !(id >= 0.0 && id.fract() == 0.0 && id <= 2f64.powi(53)) {
                return Err(self.bad(format!(
                    "an atom id must be a whole number from 0 to 2^53 (got {id})"
                )));
            }
            let mut p = c.position.map(|k| values[k]);
            for k in 0..3 {
                match c.coordinates {
                    Coordinates::Scaled => p[k] = bounds[k][0] + p[k] * length[k],
                    Coordinates::Wrapped => {
                        if let Some(image) = c.image {
                            p[k] += values[image[k]] * length[k];
                        }
                    }
                    Coordinates::Unwrapped => {}
                }
                let [lo, hi] = limits[k];
                if !p[k].is_finite() || (checked[k] && !(lo..=hi).contains(&p[k])) {
                    return Err(self.bad(format!(
                        "atom {id} is at {} = {:e}, outside the box ({} to {}, give or take {})",
                        axes[k],
                        p[k],
                        bounds[k][0],
                        bounds[k][1],
                        // Four significant digits: the slack is a tolerance, not a datum.
                        format!("{:.3e}", slack)
                            .parse::<f64>()
                            .map_or_else(|_| slack.to_string(), |v| v.to_string()),
                    )));
                }
            }
            if let Some((r, scale)) = c.radius
                && values[r] < 0.0
            {
                return Err(self.bad(format!(
                    "atom {id} has a negative {} ({})",
                    if scale == 1.0 { "radius" } else { "diameter" },
                    values[r]
                )));
            }
            if !keep {
                continue;
            }
            s.id.push(id as u64);
            if let (Some(k), Some(kinds)) = (c.kind, s.kind.as_mut()) {
                kinds.push(values[k] as u32);
            }
            s.position.push(p);
            if let (Some(v), Some(vel)) = (c.velocity, s.velocity.as_mut()) {
                vel.push(v.map(|k| values[k]));
            }
            if let (Some((r, scale)), Some(radii)) = (c.radius, s.radius.as_mut()) {
                radii.push(values[r] * scale);
            }
        }
        Ok(s)
    }
}

/// Every snapshot of `files`, in order, one at a time; timesteps must increase strictly
/// from snapshot to snapshot, across files too.
pub struct Snapshots {
    files: std::vec::IntoIter<PathBuf>,
    current: Option<DumpReader>,
    /// The previous snapshot's timestep and where it was read.
    last: Option<(u64, String)>,
    /// Whether atoms are kept (false: checked and dropped, for [`check`]).
    keep: bool,
    /// Snapshots read so far, from every file.
    count: usize,
    /// Whether an error was returned: the iterator ends after its first error.
    failed: bool,
}

impl Snapshots {
    /// The snapshots of `files` (from [`files`]).
    pub fn new(files: Vec<PathBuf>) -> Self {
        Self {
            files: files.into_iter(),
            current: None,
            last: None,
            keep: true,
            count: 0,
            failed: false,
        }
    }
}

impl Iterator for Snapshots {
    type Item = Result<Snapshot>;

    fn next(&mut self) -> Option<Result<Snapshot>> {
        if self.failed {
            return None;
        }
        let next = self.advance();
        self.failed = matches!(next, Some(Err(_)));
        next
    }
}

impl Snapshots {
    /// The next snapshot or error, across files.
    fn advance(&mut self) -> Option<Result<Snapshot>> {
        loop {
            if self.current.is_none() {
                let path = self.files.next()?;
                match DumpReader::open(&path) {
                    Ok(r) => self.current = Some(r),
                    Err(e) => return Some(Err(e)),
                }
            }
            let reader = self.current.as_mut().expect("opened above");
            if reader.line == 0 {
                reader.snapshot = self.count;
            }
            let start = reader.line + 1;
            match reader.read_snapshot(self.keep) {
                Ok(Some(s)) => {
                    let here = format!("{}:{start}", reader.path.display());
                    if let Some((last, at)) = &self.last
                        && s.timestep <= *last
                    {
                        let what = if s.timestep == *last {
                            "again: a snapshot repeated"
                        } else {
                            "after a later one: snapshots out of order"
                        };
                        return Some(Err(reader.bad_at(
                            start + 1,
                            format!(
                                "timestep {} comes {what} (timestep {last} at {at}); timesteps must increase",
                                s.timestep
                            ),
                        )));
                    }
                    self.last = Some((s.timestep, here));
                    self.count += 1;
                    return Some(Ok(s));
                }
                Ok(None) => self.current = None,
                Err(e) => return Some(Err(e)),
            }
        }
    }
}

/// What [`check`] found: the first snapshot (atoms kept) and how many there are.
#[derive(Debug, Clone)]
pub struct Checked {
    /// The dump's first snapshot.
    pub first: Snapshot,
    /// Its number of snapshots.
    pub snapshots: usize,
}

/// Reads every snapshot of `files` once, holding each to the rules of this module, and keeps
/// only the first: the whole dump is checked before any work starts, in the memory of one
/// line and one snapshot. `None` if the files hold no snapshot.
pub fn check(files: Vec<PathBuf>) -> Result<Option<Checked>> {
    let mut snapshots = Snapshots::new(files);
    let Some(first) = snapshots.next().transpose()? else {
        return Ok(None);
    };
    snapshots.keep = false;
    let mut count = 1;
    for s in snapshots {
        s?;
        count += 1;
    }
    Ok(Some(Checked {
        first,
        snapshots: count,
    }))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn globs_match_and_sort_naturally() {
        let g: Vec<char> = "dump.*.gz".chars().collect();
        assert!(matches(&g, &"dump.10.gz".chars().collect::<Vec<_>>()));
        assert!(!matches(&g, &"dump.10".chars().collect::<Vec<_>>()));
        let mut names = ["dump.10", "dump.9", "dump.100", "dump.2.gz"];
        names.sort_by_key(|n| natural_key(n));
        assert_eq!(names, ["dump.2.gz", "dump.9", "dump.10", "dump.100"]);
    }

    /// The recursive definition the matcher must agree with (exponential, for short cases).
    fn reference(p: &[char], n: &[char]) -> bool {
        match (p.first(), n.first()) {
            (None, None) => true,
            (Some('*'), _) => reference(&p[1..], n) || (!n.is_empty() && reference(p, &n[1..])),
            (Some('?'), Some(_)) => reference(&p[1..], &n[1..]),
            (Some(a), Some(b)) if a == b => reference(&p[1..], &n[1..]),
            _ => false,
        }
    }

    #[test]
    fn the_matcher_agrees_with_the_definition_and_many_stars_are_instant() {
        let chars = |s: &str| s.chars().collect::<Vec<char>>();
        // Every pattern of up to 4 symbols from {a, b, ?, *} against every name of up to 5
        // letters from {a, b}.
        let symbols = ['a', 'b', '?', '*'];
        let mut patterns = vec![String::new()];
        for _ in 0..4 {
            let longer: Vec<String> = patterns
                .iter()
                .flat_map(|p| symbols.iter().map(move |c| format!("{p}{c}")))
                .collect();
            patterns.extend(longer);
        }
        patterns.sort();
        patterns.dedup();
        let mut names = vec![String::new()];
        for _ in 0..5 {
            let longer: Vec<String> = names
                .iter()
                .flat_map(|n| ['a', 'b'].iter().map(move |c| format!("{n}{c}")))
                .collect();
            names.extend(longer);
        }
        names.sort();
        names.dedup();
        for p in &patterns {
            for n in &names {
                assert_eq!(
                    matches(&chars(p), &chars(n)),
                    reference(&chars(p), &chars(n)),
                    "{p:?} against {n:?}"
                );
            }
        }
        // 14 stars against a 120-character name that almost matches: over a minute for the
        // recursive matcher, nothing for this one.
        let pattern = chars(&format!("{}b", "a*".repeat(14)));
        let name = chars(&"a".repeat(120));
        assert!(!matches(&pattern, &name));
        let mut hit = name.clone();
        hit.push('b');
        assert!(matches(&pattern, &hit));
        assert!(matches(&chars("dump.*.*.gz"), &chars("dump.1.2.gz")));
        assert!(!matches(&chars("dump.*.*.gz"), &chars("dump.1.gz")));
    }

    #[test]
    fn columns_in_any_order_and_every_coordinate_kind() {
        let c = Columns::parse(&["type", "zs", "id", "xs", "ys", "diameter"]).unwrap();
        assert_eq!((c.id, c.kind, c.position), (2, Some(0), [3, 4, 1]));
        assert_eq!(c.coordinates, Coordinates::Scaled);
        assert_eq!(c.radius, Some((5, 0.5)));
        let c = Columns::parse(&["id", "x", "y", "z", "xu", "yu", "zu"]).unwrap();
        assert_eq!(c.coordinates, Coordinates::Unwrapped);
        assert!(Columns::parse(&["id", "x", "y"]).is_err());
        assert!(Columns::parse(&["x", "y", "z"]).is_err());
    }
}
