//! The dump reader on small hand-written LAMMPS dumps: known positions, velocities and radii
//! in every column order and coordinate kind, plain and gzipped alike, globs in natural order,
//! and one line naming the file and line for each malformed case.

use flate2::Compression;
use flate2::write::GzEncoder;
use siloflow::dump::{DumpReader, Snapshot, Snapshots, files};
use std::io::Write;
use std::path::{Path, PathBuf};

fn scratch(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("siloflow-dump-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

/// Two snapshots of three atoms in a box 10 x 4 x 20, periodic in y; columns shuffled.
const DUMP: &str = "ITEM: TIMESTEP
1000
ITEM: NUMBER OF ATOMS
3
ITEM: BOX BOUNDS ff pp ff
-5.0 5.0
0.0 4.0
0.0 20.0
ITEM: ATOMS vz id x y z type vx vy radius
-1.0 2 1.0 1.0 10.0 1 0.0 0.0 0.5
-2.0 1 -1.0 2.0 12.0 2 0.5 0.0 0.55
0.0 3 0.0 3.0 5.0 1 0.0 0.0 0.45
ITEM: TIMESTEP
2000
ITEM: NUMBER OF ATOMS
3
ITEM: BOX BOUNDS ff pp ff
-5.0 5.0
0.0 4.0
0.0 20.0
ITEM: ATOMS vz id x y z type vx vy radius
-1.0 2 1.0 1.0 9.0 1 0.0 0.0 0.5
-2.0 1 -0.5 2.0 10.0 2 0.5 0.0 0.55
0.0 3 0.0 3.0 5.0 1 0.0 0.0 0.45
";

fn read_all(path: &Path) -> Vec<Snapshot> {
    Snapshots::new(vec![path.to_path_buf()])
        .collect::<Result<Vec<_>, _>>()
        .unwrap()
}

#[test]
fn a_hand_written_dump_reads_back_exactly_plain_or_gzipped() {
    let dir = scratch("plain");
    let plain = dir.join("dump.txt");
    std::fs::write(&plain, DUMP).unwrap();
    let gz = dir.join("dump.txt.gz");
    let mut e = GzEncoder::new(std::fs::File::create(&gz).unwrap(), Compression::default());
    e.write_all(DUMP.as_bytes()).unwrap();
    e.finish().unwrap();
    let snapshots = read_all(&plain);
    assert_eq!(snapshots, read_all(&gz));
    assert_eq!(snapshots.len(), 2);
    let s = &snapshots[1];
    assert_eq!(s.timestep, 2000);
    assert_eq!(s.periodic, [false, true, false]);
    assert_eq!(s.bounds, [[-5.0, 5.0], [0.0, 4.0], [0.0, 20.0]]);
    assert_eq!(s.id, vec![2, 1, 3]);
    assert_eq!(s.kind, Some(vec![1, 2, 1]));
    assert_eq!(s.position[1], [-0.5, 2.0, 10.0]);
    assert_eq!(s.velocity.as_ref().unwrap()[1], [0.5, 0.0, -2.0]);
    assert_eq!(s.radius, Some(vec![0.5, 0.55, 0.45]));
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn scaled_and_image_flagged_coordinates_become_positions() {
    let dir = scratch("coords");
    let text = "ITEM: TIMESTEP\n0\nITEM: NUMBER OF ATOMS\n2\nITEM: BOX BOUNDS pp pp ff\n\
        -5 5\n0 4\n0 20\nITEM: ATOMS id xs ys zs diameter\n1 0.25 0.5 0.1 1.0\n2 1 0 0.5 0.9\n\
        ITEM: TIMESTEP\n1\nITEM: NUMBER OF ATOMS\n1\nITEM: BOX BOUNDS pp pp ff\n\
        -5 5\n0 4\n0 20\nITEM: ATOMS id x y z ix iy iz\n1 4.5 1 2 -1 2 0\n";
    let path = dir.join("d");
    std::fs::write(&path, text).unwrap();
    let s = read_all(&path);
    assert_eq!(s[0].position, vec![[-2.5, 2.0, 2.0], [5.0, 0.0, 10.0]]);
    assert_eq!(s[0].radius, Some(vec![0.5, 0.45]));
    assert_eq!(s[0].velocity, None);
    // x = 4.5 one box to the left (-10), y = 1 two boxes up (+8).
    assert_eq!(s[1].position, vec![[-5.5, 9.0, 2.0]]);
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_glob_reads_its_files_in_natural_order() {
    let dir = scratch("glob");
    for step in [9u64, 10, 100] {
        let text = DUMP.replacen("1000", &step.to_string(), 1);
        let one = &text[..text.find("ITEM: TIMESTEP\n2000").unwrap()];
        std::fs::write(dir.join(format!("dump.{step}.txt")), one).unwrap();
    }
    std::fs::write(dir.join("other.txt"), "not a dump").unwrap();
    let found = files(&dir.join("dump.*.txt"), "dump").unwrap();
    let steps: Vec<u64> = Snapshots::new(found).map(|s| s.unwrap().timestep).collect();
    assert_eq!(steps, vec![9, 10, 100]);
    let none = files(&dir.join("nothing.*"), "model.dump")
        .unwrap_err()
        .to_string();
    assert!(none.starts_with("model.dump: no file matches"), "{none}");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn malformed_dumps_name_the_file_and_the_line() {
    let dir = scratch("bad");
    let cases = [
        (
            DUMP.replacen("1000", "ten", 1),
            2,
            "the timestep must be a number",
        ),
        (
            DUMP.replacen("ff pp ff", "ff pp", 1),
            5,
            "BOX BOUNDS needs three boundary flags",
        ),
        (
            DUMP.replacen(" id x y z", " x y z", 1),
            9,
            "the ATOMS columns have no id",
        ),
        (
            DUMP.replacen("-2.0 1 -1.0 2.0 12.0", "-2.0 1 -1.0 2.0", 1),
            11,
            "an atom needs 9 values",
        ),
        (
            DUMP.replacen("0.0 3 0.0 3.0 5.0 1", "0.0 3 0.0 3.0 nan 1", 1),
            12,
            "finite",
        ),
        (
            DUMP[..DUMP.rfind("0.0 3 0.0 3.0 5.0 1").unwrap()].to_string(),
            24,
            "the file ends where an atom should be",
        ),
        (
            DUMP.replacen("ITEM: NUMBER OF ATOMS", "ITEM: ATOMS", 1),
            3,
            "expected ITEM: NUMBER OF ATOMS",
        ),
    ];
    for (k, (text, line, problem)) in cases.iter().enumerate() {
        let path = dir.join(format!("bad{k}"));
        std::fs::write(&path, text).unwrap();
        let mut reader = DumpReader::open(&path).unwrap();
        let error = loop {
            match reader.next_snapshot() {
                Ok(Some(_)) => continue,
                Ok(None) => panic!("case {k} read without error"),
                Err(e) => break e,
            }
        };
        let message = error.to_string();
        let prefix = format!("{}:{line}: ", path.display());
        assert!(
            message.starts_with(&prefix) && message.contains(problem) && !message.contains('\n'),
            "case {k}: {message}"
        );
        assert!(error.is_bad_input(), "case {k} must be bad input (exit 2)");
    }
    let _ = std::fs::remove_dir_all(&dir);
}

/// Errors name the snapshot (numbered over every file of the dump) and its timestep, and
/// only once one has begun: damage before a snapshot's first line names none.
#[test]
fn errors_name_the_snapshot_they_are_in() {
    let dir = scratch("which");
    std::fs::write(dir.join("d.1"), DUMP).unwrap();
    std::fs::write(
        dir.join("d.2"),
        DUMP.replacen("1000", "3000", 1)
            .replacen("2000", "4000", 1)
            .replacen("1.0 1.0 9.0", "1.0 1.0 nan", 1),
    )
    .unwrap();
    std::fs::write(dir.join("d.3"), "1".repeat(70_000)).unwrap();
    let found = files(&dir.join("d.*"), "dump").unwrap();
    let errors: Vec<String> = Snapshots::new(found.clone())
        .filter_map(|s| s.err().map(|e| e.to_string()))
        .collect();
    assert_eq!(errors.len(), 1, "{errors:?}");
    assert!(
        errors[0].contains("d.2:22: snapshot 4 (timestep 4000): atom values must be finite"),
        "{}",
        errors[0]
    );
    std::fs::write(
        dir.join("d.2"),
        DUMP.replacen("1000", "3000", 1).replacen("2000", "4000", 1),
    )
    .unwrap();
    let e = Snapshots::new(found)
        .find_map(|s| s.err())
        .unwrap()
        .to_string();
    assert!(
        e.ends_with(
            "d.3:1: the line is longer than 65536 bytes: not a text dump, or a damaged one"
        ),
        "{e}"
    );
    let _ = std::fs::remove_dir_all(&dir);
}

/// The box check catches the far, not the near: an atom 0.4 past a 4-long periodic side of a
/// 20-long box (half a neighbour skin, as LAMMPS writes between re-neighbourings) is read;
/// one 1.5 past it, beyond 5 % of the longest side, is refused naming it.
#[test]
fn the_box_slack_is_a_share_of_the_longest_side() {
    let dir = scratch("slack");
    let path = dir.join("d");
    std::fs::write(&path, DUMP.replacen("1.0 1.0 10.0", "1.0 4.4 10.0", 1)).unwrap();
    assert_eq!(read_all(&path)[0].position[0], [1.0, 4.4, 10.0]);
    std::fs::write(&path, DUMP.replacen("1.0 1.0 10.0", "1.0 5.5 10.0", 1)).unwrap();
    let e = Snapshots::new(vec![path.clone()])
        .find_map(|s| s.err())
        .unwrap()
        .to_string();
    assert!(
        e.ends_with(":10: snapshot 1 (timestep 1000): atom 2 is at y = 5.5e0, outside the box (0 to 4, give or take 1)"),
        "{e}"
    );
    let _ = std::fs::remove_dir_all(&dir);
}
