//! `siloflow bench skipping`: what asking for less saves, on the shipped thesis-2d scene.

use crate::error::{Error, Result};
use crate::probe::Table;
use std::fmt::Write;
use std::path::Path;

/// The shipped thesis-2d scene: all three models, every score.
const SKIPPING_SCENE: &str = include_str!("../../comparisons/thesis-2d.toml");

/// `siloflow bench skipping`: the thesis-2d comparison as shipped (mean flow, streamlines,
/// mixing, diffusivity) against the same scene asking for mean flow only, and, for the spot
/// model, mean flow only with spots kept to the top instead of retired above the highest
/// profile height. Writes `skipping.csv` into `out` and returns a table of CPU seconds per
/// model (all replicas) and their ratio to the full scene.
pub fn skipping(out: &Path) -> Result<String> {
    let full = crate::scene::Scene::parse(SKIPPING_SCENE, "thesis-2d.toml", "thesis-2d")?;
    let mut mean_flow = full.clone();
    mean_flow.compare.layer_thickness = None;
    mean_flow.compare.diffusion = None;
    mean_flow.compare.streamline_seeds = None;
    let mut kept = mean_flow.clone();
    for m in &mut kept.models {
        if let crate::scene::ModelConfig::Spot(c) = m {
            c.retire_early = false;
        }
    }
    let variants = [
        ("everything", &full),
        ("mean flow only", &mean_flow),
        ("mean flow only, spots kept to the top", &kept),
    ];
    let mut seconds = Vec::new();
    for (name, scene) in variants {
        let c = crate::compare::compare(scene, scene.seed, 2, false)?;
        let per_model: Vec<(String, f64)> = scene
            .models
            .iter()
            .enumerate()
            .map(|(m, model)| {
                let cpu = c
                    .runs
                    .iter()
                    .filter(|(k, _, _)| *k == m)
                    .map(|(_, _, r)| r.cpu_seconds)
                    .sum();
                (model.name().to_string(), cpu)
            })
            .collect();
        seconds.push((name, per_model));
    }
    let mut text = String::new();
    let _ = writeln!(
        text,
        "{:>8} {:>40} {:>10} {:>10}",
        "model", "asks for", "CPU s", "saving"
    );
    let mut table = Table::new(
        "skipping",
        &["model", "variant", "cpu_seconds", "ratio_to_everything"],
    );
    for (m, (model, everything)) in seconds[0].1.iter().enumerate() {
        for (variant, per_model) in &seconds {
            let cpu = per_model[m].1;
            let is_spot = matches!(full.models[m], crate::scene::ModelConfig::Spot(_));
            if variant.contains("kept") && !is_spot {
                continue;
            }
            let _ = writeln!(
                text,
                "{model:>8} {variant:>40} {cpu:>10.3} {:>9.2}x",
                everything / cpu
            );
            table.rows.push(vec![
                model.clone(),
                variant.to_string(),
                cpu.to_string(),
                (everything / cpu).to_string(),
            ]);
        }
    }
    std::fs::create_dir_all(out).map_err(|e| Error::io(out, e))?;
    crate::driver::write_csv(&out.join("skipping.csv"), &table)?;
    Ok(text)
}
