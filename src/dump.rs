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
//! malformed file is one error naming the file, the line and the problem.

use crate::error::{Error, InvalidField, Result};
use flate2::read::MultiGzDecoder;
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
    buffer: String,
}

/// Opens `path`, plain or gzipped.
fn open(path: &Path) -> Result<Box<dyn BufRead + Send>> {
    let mut file = File::open(path).map_err(|e| Error::io(path, e))?;
    let mut magic = [0u8; 2];
    let n = file.read(&mut magic).map_err(|e| Error::io(path, e))?;
    let file = File::open(path).map_err(|e| Error::io(path, e))?;
    Ok(if n == 2 && magic == [0x1f, 0x8b] {
        Box::new(BufReader::new(MultiGzDecoder::new(file)))
    } else {
        Box::new(BufReader::new(file))
    })
}

impl DumpReader {
    /// A reader of the dump file `path`.
    pub fn open(path: &Path) -> Result<Self> {
        Ok(Self {
            path: path.to_path_buf(),
            lines: open(path)?,
            line: 0,
            buffer: String::new(),
        })
    }

    fn bad(&self, problem: impl Into<String>) -> Error {
        Error::Invalid(InvalidField::new(
            format!("{}:{}", self.path.display(), self.line),
            problem,
        ))
    }

    /// The next line without its end, or none at the end of the file.
    fn next_line(&mut self) -> Result<Option<&str>> {
        self.buffer.clear();
        let n = self.lines.read_line(&mut self.buffer).map_err(|e| {
            Error::Invalid(InvalidField::new(
                format!("{}:{}", self.path.display(), self.line + 1),
                format!("unreadable: {e}"),
            ))
        })?;
        if n == 0 {
            return Ok(None);
        }
        self.line += 1;
        Ok(Some(self.buffer.trim_end()))
    }

    fn expect_line(&mut self, what: &str) -> Result<String> {
        match self.next_line()? {
            Some(l) => Ok(l.to_string()),
            None => Err(Error::Invalid(InvalidField::new(
                format!("{}:{}", self.path.display(), self.line + 1),
                format!("the file ends where {what} should be"),
            ))),
        }
    }

    fn expect_item(&mut self, item: &str) -> Result<String> {
        let line = self.expect_line(&format!("ITEM: {item}"))?;
        match line.strip_prefix("ITEM: ") {
            Some(rest) if rest.starts_with(item) => Ok(rest[item.len()..].trim().to_string()),
            _ => Err(self.bad(format!("expected ITEM: {item}, found {line:?}"))),
        }
    }

    fn number<T: std::str::FromStr>(&self, text: &str, what: &str) -> Result<T> {
        text.trim()
            .parse()
            .map_err(|_| self.bad(format!("{what} must be a number (got {text:?})")))
    }

    /// The next snapshot, or none at the end of the file.
    pub fn next_snapshot(&mut self) -> Result<Option<Snapshot>> {
        let first = loop {
            match self.next_line()? {
                None => return Ok(None),
                Some(l) if l.trim().is_empty() => continue,
                Some(l) => break l.to_string(),
            }
        };
        if first != "ITEM: TIMESTEP" {
            return Err(self.bad(format!("expected ITEM: TIMESTEP, found {first:?}")));
        }
        let timestep = self.expect_line("the timestep")?;
        let timestep: u64 = self.number(&timestep, "the timestep")?;
        self.expect_item("NUMBER OF ATOMS")?;
        let count = self.expect_line("the number of atoms")?;
        let count: usize = self.number(&count, "the number of atoms")?;
        let (bounds, periodic) = self.box_bounds()?;
        let header = self.expect_item("ATOMS")?;
        let names: Vec<&str> = header.split_whitespace().collect();
        let columns = Columns::parse(&names).map_err(|p| self.bad(p))?;
        self.atoms(timestep, count, bounds, periodic, &columns)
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
                "BOX BOUNDS needs three boundary flags such as pp pp ff (got {flags:?})"
            )));
        }
        let periodic = [0, 1, 2].map(|k| boundary[k] == "pp");
        let mut bounds = [[0.0; 2]; 3];
        for b in &mut bounds {
            let line = self.expect_line("a box bound")?;
            let v: Vec<&str> = line.split_whitespace().collect();
            if v.len() != if triclinic { 3 } else { 2 } {
                return Err(self.bad(format!("a box bound needs lo and hi (got {line:?})")));
            }
            *b = [
                self.number(v[0], "a box bound")?,
                self.number(v[1], "a box bound")?,
            ];
        }
        Ok((bounds, periodic))
    }

    fn atoms(
        &mut self,
        timestep: u64,
        count: usize,
        bounds: [[f64; 2]; 3],
        periodic: [bool; 3],
        c: &Columns,
    ) -> Result<Snapshot> {
        let mut s = Snapshot {
            timestep,
            bounds,
            periodic,
            id: Vec::with_capacity(count),
            kind: c.kind.map(|_| Vec::with_capacity(count)),
            position: Vec::with_capacity(count),
            velocity: c.velocity.map(|_| Vec::with_capacity(count)),
            radius: c.radius.map(|_| Vec::with_capacity(count)),
        };
        let length = [0, 1, 2].map(|k| bounds[k][1] - bounds[k][0]);
        let mut values = Vec::with_capacity(c.count);
        for _ in 0..count {
            let line = self.expect_line("an atom")?;
            values.clear();
            for word in line.split_whitespace() {
                values.push(word.parse::<f64>().map_err(|_| {
                    self.bad(format!("atom values must be numbers (got {word:?})"))
                })?);
            }
            if values.len() != c.count {
                return Err(self.bad(format!(
                    "an atom needs {} values, one per ATOMS column (got {})",
                    c.count,
                    values.len()
                )));
            }
            if values.iter().any(|v| !v.is_finite()) {
                return Err(self.bad("atom values must be finite"));
            }
            s.id.push(values[c.id] as u64);
            if let (Some(k), Some(kinds)) = (c.kind, s.kind.as_mut()) {
                kinds.push(values[k] as u32);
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

/// Whether `name` matches `pattern` with `*` (any run) and `?` (any one character).
fn matches(pattern: &[char], name: &[char]) -> bool {
    match (pattern.first(), name.first()) {
        (None, None) => true,
        (Some('*'), _) => {
            matches(&pattern[1..], name) || (!name.is_empty() && matches(pattern, &name[1..]))
        }
        (Some('?'), Some(_)) => matches(&pattern[1..], &name[1..]),
        (Some(p), Some(n)) if p == n => matches(&pattern[1..], &name[1..]),
        _ => false,
    }
}

/// A name's sort key: its runs of digits (as numbers) and of other characters, in turn.
type NaturalKey = Vec<(bool, u128, String)>;

/// Natural order: runs of digits compare as numbers, so `dump.9` comes before `dump.10`.
fn natural_key(name: &str) -> NaturalKey {
    let mut key = Vec::new();
    let mut rest = name;
    while !rest.is_empty() {
        let digits = rest.chars().take_while(|c| c.is_ascii_digit()).count();
        let (part, tail) = if digits > 0 {
            rest.split_at(digits)
        } else {
            rest.split_at(
                rest.find(|c: char| c.is_ascii_digit())
                    .unwrap_or(rest.len()),
            )
        };
        key.push((digits > 0, part.parse().unwrap_or(0), part.to_string()));
        rest = tail;
    }
    key
}

/// The files a dump path names: itself, or with `*` or `?` in its file name every matching
/// file of its directory in natural order. `field` names the setting in errors.
pub fn files(pattern: &Path, field: &str) -> Result<Vec<PathBuf>> {
    let name = pattern
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    if !name.contains(['*', '?']) {
        return if pattern.is_file() {
            Ok(vec![pattern.to_path_buf()])
        } else {
            Err(Error::Invalid(InvalidField::new(
                field,
                format!("{} is not a file", pattern.display()),
            )))
        };
    }
    let dir = pattern.parent().filter(|d| !d.as_os_str().is_empty());
    let dir = dir.unwrap_or(Path::new("."));
    let glob: Vec<char> = name.chars().collect();
    let mut found: Vec<(NaturalKey, PathBuf)> = std::fs::read_dir(dir)
        .map_err(|e| Error::io(dir, e))?
        .filter_map(|e| e.ok())
        .map(|e| e.path())
        .filter(|p| p.is_file())
        .filter_map(|p| {
            let n = p.file_name()?.to_string_lossy().into_owned();
            let chars: Vec<char> = n.chars().collect();
            matches(&glob, &chars).then(|| (natural_key(&n), p))
        })
        .collect();
    if found.is_empty() {
        return Err(Error::Invalid(InvalidField::new(
            field,
            format!("no file matches {}", pattern.display()),
        )));
    }
    found.sort();
    Ok(found.into_iter().map(|(_, p)| p).collect())
}

/// Every snapshot of `files`, in order, one at a time.
pub struct Snapshots {
    files: std::vec::IntoIter<PathBuf>,
    current: Option<DumpReader>,
}

impl Snapshots {
    /// The snapshots of `files` (from [`files`]).
    pub fn new(files: Vec<PathBuf>) -> Self {
        Self {
            files: files.into_iter(),
            current: None,
        }
    }
}

impl Iterator for Snapshots {
    type Item = Result<Snapshot>;

    fn next(&mut self) -> Option<Result<Snapshot>> {
        loop {
            if self.current.is_none() {
                let path = self.files.next()?;
                match DumpReader::open(&path) {
                    Ok(r) => self.current = Some(r),
                    Err(e) => return Some(Err(e)),
                }
            }
            let reader = self.current.as_mut().expect("opened above");
            match reader.next_snapshot() {
                Ok(Some(s)) => return Some(Ok(s)),
                Ok(None) => self.current = None,
                Err(e) => return Some(Err(e)),
            }
        }
    }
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
