//! Particle snapshots: a spot drainage written by the `snapshots` probe and read back.
//!
//! - Round trip through siloflow's own dump reader (`src/dump.rs`, the DEM model's): every
//!   snapshot's timestep, box and periodicity, and the last one's ids, types, positions (bit
//!   for bit) and velocities against the model's particles at the end of the run.
//! - The VTK PolyData files hold the same points as the dump, and the `.pvd` lists them.
//! - A third-party reader: `tools/snapshots/check.py` reads the dump with ase and the VTK
//!   files with vtk. It runs when `SILOFLOW_PYTHON` (default `python3`) imports both;
//!   otherwise the test says that it skipped it, unless `SILOFLOW_REQUIRE_THIRD_PARTY` is
//!   set (`tools/snapshots/check-third-party.sh` installs them into a venv and sets it).

use siloflow::Scene;
use siloflow::driver;
use siloflow::dump::DumpReader;
use std::path::{Path, PathBuf};
use std::process::Command;

fn scratch(name: &str) -> PathBuf {
    let dir =
        std::env::temp_dir().join(format!("siloflow-snapshots-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

const SCENE: &str = r#"version = 1
seed = 11
[silo]
width = 12.0
thickness = 7.0
height = 14.0
orifice = { type = "slot", width = 5.0 }
[[model]]
preset = "spot-thesis-2003"
regime = "draining"
[[probe]]
type = "snapshots"
every = 40
layer = 3.5
[run]
drained = 60.0
"#;

/// The ascii numbers of the `<DataArray ... Name="name" ...>` of a VTK file.
fn data_array(text: &str, name: &str) -> Vec<f64> {
    let head = format!("Name=\"{name}\"");
    let start = text
        .find(&head)
        .unwrap_or_else(|| panic!("no {name} array"));
    let body = &text[start..];
    let open = body.find('>').unwrap() + 1;
    let close = body.find("</DataArray>").unwrap();
    body[open..close]
        .split_whitespace()
        .map(|v| v.parse().unwrap())
        .collect()
}

#[test]
fn a_spot_drainage_round_trips_through_the_dump_reader_and_vtk_files() {
    let scene = Scene::parse(SCENE, "snapshots.toml", "snapshots").unwrap();
    let bar = driver::progress(&scene, "spot", false);
    let (run, model) = driver::run_job(&scene, 0, 0, 11, scene.probes(), &bar).unwrap();
    let dir = scratch("round-trip");
    for (name, bytes) in &run.files {
        std::fs::write(dir.join(name), bytes).unwrap();
    }
    let table = &run.tables[0];
    let steps: Vec<u64> = table.rows.iter().map(|r| r[1].parse().unwrap()).collect();
    assert!(steps.len() >= 3, "start, every 40 steps, end: {steps:?}");
    assert_eq!(steps[0], 0);
    // The snapshots count the clock's steps; the work counters the warm start's too.
    assert_eq!(*steps.last().unwrap(), run.work.steps - run.warm_up.0);

    let mut reader = DumpReader::open(&dir.join("snapshots.dump")).unwrap();
    let mut snapshots = Vec::new();
    while let Some(s) = reader.next_snapshot().unwrap() {
        snapshots.push(s);
    }
    assert_eq!(snapshots.len(), steps.len());
    for (s, &step) in snapshots.iter().zip(&steps) {
        assert_eq!(s.timestep, step);
        assert_eq!(s.bounds, [[0.0, 12.0], [0.0, 7.0], [0.0, 14.0]]);
        assert_eq!(s.periodic, [false; 3], "walls on every side");
    }
    // The last snapshot is the model's packing at the end, bit for bit.
    let view = model.view();
    let set = view.particles.expect("a particle model");
    let last = snapshots.last().unwrap();
    let present: Vec<usize> = (0..set.count())
        .filter(|&id| set.position(id).is_some())
        .collect();
    assert!(present.len() < set.count(), "a drainage loses particles");
    assert_eq!(last.id.len(), present.len());
    let kinds = last.kind.as_ref().expect("types are written");
    let velocities = last.velocity.as_ref().expect("velocities are written");
    let before = &snapshots[snapshots.len() - 2];
    let elapsed = (last.timestep - before.timestep) as f64;
    for (k, &id) in present.iter().enumerate() {
        assert_eq!(last.id[k], id as u64 + 1, "ids are the model's plus one");
        let p = set.position(id).unwrap();
        assert_eq!(last.position[k], [p.x, p.y, p.z], "particle {id}");
        let colour = (set.origin(id).z / 3.5).floor() as u32 + 1;
        assert_eq!(kinds[k], colour);
        // Its velocity is the displacement since the snapshot before, per step.
        let j = before.id.iter().position(|&i| i == last.id[k]).unwrap();
        for (a, v) in velocities[k].iter().enumerate() {
            let expected = (last.position[k][a] - before.position[j][a]) / elapsed;
            assert!((v - expected).abs() < 1e-12, "velocity of {id}");
        }
    }
    // The VTK files hold the dump's points, and the series lists them with their steps.
    let pvd = std::fs::read_to_string(dir.join("snapshots.pvd")).unwrap();
    for (k, (s, step)) in snapshots.iter().zip(&steps).enumerate() {
        let file = format!("snapshots_{k:04}.vtp");
        assert!(pvd.contains(&format!(
            "timestep=\"{step}\" group=\"\" part=\"0\" file=\"{file}\""
        )));
        let vtp = std::fs::read_to_string(dir.join(&file)).unwrap();
        let points = data_array(&vtp, "Points");
        let ids = data_array(&vtp, "id");
        assert_eq!(ids.len(), s.id.len());
        for (i, p) in s.position.iter().enumerate() {
            assert_eq!(ids[i], s.id[i] as f64);
            assert_eq!(&points[3 * i..3 * i + 3], p);
        }
    }
    third_party(&dir, &run.tables[0]);
    let _ = std::fs::remove_dir_all(&dir);
}

/// Runs `tools/snapshots/check.py` (ase for the dump, vtk for the VTK files) on `dir`, or
/// says that it skipped it.
fn third_party(dir: &Path, table: &siloflow::probe::Table) {
    let python = std::env::var("SILOFLOW_PYTHON").unwrap_or_else(|_| "python3".into());
    let has = Command::new(&python)
        .args(["-c", "import ase, vtk"])
        .output()
        .is_ok_and(|o| o.status.success());
    if !has {
        assert!(
            std::env::var_os("SILOFLOW_REQUIRE_THIRD_PARTY").is_none(),
            "{python} cannot import ase and vtk, and SILOFLOW_REQUIRE_THIRD_PARTY is set"
        );
        println!(
            "skipped the third-party check: {python} cannot import ase and vtk (tools/snapshots/check-third-party.sh installs them and runs it)"
        );
        return;
    }
    let csv = dir.join("snapshots.csv");
    let mut text = String::from("model,snapshot,step,drained [V_p],particles\n");
    for r in &table.rows {
        text += &format!("spot,{}\n", r.join(","));
    }
    std::fs::write(&csv, text).unwrap();
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("tools/snapshots/check.py");
    let out = Command::new(&python)
        .arg(script)
        .arg(dir)
        .arg(&csv)
        .arg("spot")
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout);
    println!("{stdout}{}", String::from_utf8_lossy(&out.stderr));
    assert!(
        out.status.success() && stdout.contains("OK:"),
        "the third-party check failed"
    );
}
