//! The dump files a DEM model reads: a glob pattern (`*` and `?` in the file name) matched
//! against its folder in linear time, the matches ordered naturally (`dump.9` before
//! `dump.10`).

use crate::error::{Error, InvalidField, Result};
use std::path::{Path, PathBuf};

/// Whether `name` matches `pattern` with `*` (any run) and `?` (any one character).
///
/// The classic two-pointer match: on a mismatch the last `*` seen takes one more character
/// and the match resumes after it. Going back only to the last star is enough (an earlier
/// star can absorb nothing a later one cannot), so the time is O(pattern x name) at worst
/// and linear in practice, where recursion on every star was exponential (14 stars against
/// a 120-character name took over a minute).
pub(super) fn matches(pattern: &[char], name: &[char]) -> bool {
    let (mut p, mut n) = (0, 0);
    // The last star's position in the pattern, and where in the name its run now ends.
    let mut star: Option<(usize, usize)> = None;
    while n < name.len() {
        match pattern.get(p) {
            Some('*') => {
                star = Some((p, n));
                p += 1;
            }
            Some(&c) if c == '?' || c == name[n] => {
                p += 1;
                n += 1;
            }
            _ => match star {
                Some((sp, sn)) => {
                    star = Some((sp, sn + 1));
                    p = sp + 1;
                    n = sn + 1;
                }
                None => return false,
            },
        }
    }
    pattern[p..].iter().all(|&c| c == '*')
}

/// A name's sort key: its runs of digits (as numbers) and of other characters, in turn.
type NaturalKey = Vec<(bool, u128, String)>;

/// Natural order: runs of digits compare as numbers, so `dump.9` comes before `dump.10`.
pub(super) fn natural_key(name: &str) -> NaturalKey {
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
