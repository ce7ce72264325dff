//! The `siloflow` command line: parses arguments, calls the library, maps errors to exit
//! codes (2 for bad input, 1 for a failed run or check).

use clap::{Parser, Subcommand};
use siloflow::{Error, Scene, check, compare, driver};
use std::path::PathBuf;
use std::process::ExitCode;

#[derive(Parser)]
#[command(
    name = "siloflow",
    version,
    about = "Granular drainage from a silo: kinematic, void and spot models side by side"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Run every model of a scene and write CSV tables and a manifest.
    Run {
        /// The scene file (TOML).
        scene: PathBuf,
        /// Output base directory; results go to DIR/<scene name>/.
        #[arg(long, default_value = "out")]
        out: PathBuf,
        /// Override the scene's seed.
        #[arg(long)]
        seed: Option<u64>,
        /// No progress bars.
        #[arg(long)]
        quiet: bool,
    },
    /// Run every model of a scene side by side, score them and write a report.
    Compare {
        /// The scene file (TOML).
        scene: PathBuf,
        /// Output base directory; results go to DIR/<scene name>/.
        #[arg(long, default_value = "out")]
        out: PathBuf,
        /// Override the scene's seed.
        #[arg(long)]
        seed: Option<u64>,
        /// Worker threads (0: one per core); the result does not depend on it.
        #[arg(long, default_value_t = 0)]
        threads: usize,
        /// No progress bars.
        #[arg(long)]
        quiet: bool,
    },
    /// Benchmarks: `ladder` runs effort against error for each model; `skipping` what a
    /// scene saves by asking only for mean flow.
    Bench {
        /// Which benchmark: ladder or skipping.
        name: String,
        /// ckm, void, spot or all.
        #[arg(long, default_value = "all")]
        model: String,
        /// Directory for ladder.csv, ladder.svg and ladder.png (or skipping.csv).
        #[arg(long, default_value = "out/bench")]
        out: PathBuf,
    },
    /// Self-checks against exact results; ends with PASS or FAIL.
    Check {
        /// Which check: ckm, lattices, walks or vm-limit.
        name: String,
    },
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    match execute(cli.command) {
        Ok(code) => code,
        Err(e) => {
            eprintln!("siloflow: {e}");
            ExitCode::from(if e.is_bad_input() { 2 } else { 1 })
        }
    }
}

fn execute(command: Command) -> Result<ExitCode, Error> {
    match command {
        Command::Run {
            scene,
            out,
            seed,
            quiet,
        } => {
            let scene = Scene::load(&scene)?;
            let seed = seed.unwrap_or(scene.seed);
            let runs = driver::run_scene(&scene, seed, !quiet)?;
            let dir = driver::write_outputs(&scene, seed, &runs, &out)?;
            if !quiet {
                for r in &runs {
                    eprintln!(
                        "{:>10}: drained {} V_p in {} steps, {:.3} s",
                        r.name,
                        r.drained,
                        r.work.steps,
                        r.setup_seconds + r.run_seconds
                    );
                }
            }
            println!("{}", dir.display());
            Ok(ExitCode::SUCCESS)
        }
        Command::Compare {
            scene,
            out,
            seed,
            threads,
            quiet,
        } => {
            let scene = Scene::load(&scene)?;
            let seed = seed.unwrap_or(scene.seed);
            let comparison = compare::compare(&scene, seed, threads, !quiet)?;
            let dir = compare::write(&scene, seed, &comparison, &out)?;
            if !quiet {
                for v in comparison.band_violations(&scene) {
                    eprintln!("band not met: {v}");
                }
            }
            println!("{}", dir.display());
            Ok(ExitCode::SUCCESS)
        }
        Command::Bench { name, model, out } => {
            let text = match name.as_str() {
                "ladder" => siloflow::bench::ladder(&model, &out)?,
                "skipping" => siloflow::bench::skipping(&out)?,
                other => {
                    return Err(Error::Invalid(siloflow::InvalidField::new(
                        "bench",
                        format!("unknown benchmark {other:?}: available: ladder, skipping"),
                    )));
                }
            };
            print!("{text}");
            Ok(ExitCode::SUCCESS)
        }
        Command::Check { name } => {
            let report = match name.as_str() {
                "ckm" => check::ckm::run(false).0,
                "lattices" => check::lattices::run(),
                "walks" => check::walks::run(),
                "vm-limit" => check::vm_limit::run(),
                other => {
                    return Err(Error::Invalid(siloflow::InvalidField::new(
                        "check",
                        format!(
                            "unknown check {other:?}: available: ckm, lattices, walks, vm-limit"
                        ),
                    )));
                }
            };
            print!("{}", report.text);
            Ok(if report.passed {
                ExitCode::SUCCESS
            } else {
                ExitCode::FAILURE
            })
        }
    }
}
