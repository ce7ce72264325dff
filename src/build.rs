//! The build's identity: which binary this is, so that results of different builds are never
//! mixed. A shard's outcomes are scored again by `merge`; a build with other scoring code (a
//! changed drift removal, say) would score them differently from the build that ran them, so
//! the merge must run the very binary the shards were written by (issue 33).

use std::sync::OnceLock;

/// `siloflow <version> (build fnv1a-64:<16 hex digits>)`: the crate version and the FNV-1a
/// hash of the running executable's bytes. The hash, not the version or a git commit, says
/// which build this is: two builds of one commit with other local changes differ, and a
/// rebuilt binary of the same source on the same machine is the same file. Computed once a
/// process (a release binary of some tens of MB: tens of milliseconds). Read through
/// `/proc/self/exe` first, which still reads a binary replaced on disk since it started; if
/// neither that nor [`std::env::current_exe`] can be read the build is `unknown`, which
/// [`same_build`] never takes for a match.
pub fn program() -> &'static str {
    static PROGRAM: OnceLock<String> = OnceLock::new();
    PROGRAM.get_or_init(|| {
        let bytes = std::fs::read("/proc/self/exe")
            .or_else(|_| std::env::current_exe().and_then(std::fs::read));
        let build = match bytes {
            Ok(b) => format!("fnv1a-64:{:016x}", crate::shard::fnv1a(&b)),
            Err(_) => UNKNOWN.to_string(),
        };
        format!("siloflow {} (build {build})", env!("CARGO_PKG_VERSION"))
    })
}

/// The build named when the executable cannot be read.
const UNKNOWN: &str = "unknown";

/// Whether two programs as [`program`] names them are one build: equal, and neither unknown.
pub fn same_build(a: &str, b: &str) -> bool {
    a == b && !a.contains(&format!("(build {UNKNOWN})"))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_program_names_the_version_and_a_hash_of_this_binary() {
        let p = program();
        assert!(p.starts_with(&format!(
            "siloflow {} (build fnv1a-64:",
            env!("CARGO_PKG_VERSION")
        )));
        let exe = std::fs::read(std::env::current_exe().unwrap()).unwrap();
        assert!(
            p.contains(&format!("{:016x}", crate::shard::fnv1a(&exe))),
            "{p}"
        );
        assert!(same_build(p, program()));
    }

    #[test]
    fn unknown_builds_and_other_builds_never_match() {
        let other = "siloflow 0.1.0 (build fnv1a-64:0000000000000000)";
        assert!(!same_build(program(), other));
        let unknown = "siloflow 0.1.0 (build unknown)";
        assert!(!same_build(unknown, unknown));
        assert!(same_build(other, other));
    }
}
