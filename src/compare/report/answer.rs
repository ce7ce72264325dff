//! The report's opening: per score family, which model is nearest the reference (and the
//! data, and literature, where given), whether that is significant given the 95 % intervals,
//! and which way is better, as a sentence and a small table.

use super::document::Block;
use super::glossary::{self, FAMILY_ORDER, Judge};
use crate::compare::{Comparison, Score};
use crate::report::number;
use crate::scene::Scene;

/// What a row's models are read against.
#[derive(Debug, Clone)]
struct Target {
    /// Who gave it ("ckm", "literature (DEM)", "the data").
    label: String,
    /// Its value; none for a distance (0 is the target) or a plain direction.
    value: Option<f64>,
}

/// How a row's nearest model stands against the others.
#[derive(Debug, Clone, PartialEq)]
enum Verdict {
    /// Its interval is clear of every other model's.
    Significant,
    /// Its interval overlaps these models'.
    Overlap(Vec<String>),
    /// Some interval is missing.
    NoInterval,
    /// Only one model was scored.
    Alone,
}

/// One comparison: a score (at a height) read against a target.
struct Row {
    score: String,
    height: Option<f64>,
    target: Target,
    /// Per scene model: the cell text, when the model has the row.
    cells: Vec<Option<String>>,
    /// The nearest model and its verdict.
    best: Option<(String, Verdict)>,
}

/// The rows and sentences the opening is made of, with the totals for its first paragraph.
pub struct Answer {
    /// Family heading, sentence, table, per family.
    pub families: Vec<(String, String, Block)>,
    /// (model, nearest count, significant count), over every row.
    pub tally: Vec<(String, usize, usize)>,
    /// Rows in all.
    pub rows: usize,
}

/// The model the others are scored against: `[compare] reference`, or the first CKM (as the
/// score families choose it).
pub fn reference_name(scene: &Scene) -> Option<String> {
    scene.compare.reference.clone().or_else(|| {
        scene
            .models
            .iter()
            .find(|m| m.kind() == "ckm")
            .map(|m| m.name().to_string())
    })
}

/// A score's value and interval as one cell: "0.668 (0.651 to 0.684)", with the unit, or why
/// there is no number.
pub fn cell(s: &Score) -> String {
    if !s.value.is_finite() {
        return if s.note.starts_with("not predicted") {
            "not predicted".into()
        } else {
            "not measured".into()
        };
    }
    let (value, interval) = number::estimate(s.value, s.interval);
    let value = glossary::with_unit(&s.score, &value);
    match interval {
        Some(i) => format!("{value} ({i})"),
        None => value,
    }
}

/// How near `s` is to the row's aim on the judge's scale (lower is nearer), with the interval
/// of that nearness when `s` has one.
fn nearness(judge: Judge, target: &Target, s: &Score) -> Option<(f64, Option<(f64, f64)>)> {
    let v = s.value;
    if !v.is_finite() {
        return None;
    }
    Some(match (judge, target.value) {
        (Judge::NearTarget, Some(t)) => (
            (v - t).abs(),
            s.interval.map(|(l, h)| {
                let (a, b) = ((l - t).abs(), (h - t).abs());
                if (l..=h).contains(&t) {
                    (0.0, a.max(b))
                } else {
                    (a.min(b), a.max(b))
                }
            }),
        ),
        (Judge::Higher, _) => (-v, s.interval.map(|(l, h)| (-h, -l))),
        _ => (v, s.interval),
    })
}

/// A model ranked in a row: name, nearness and its interval.
type Candidate = (String, f64, Option<(f64, f64)>);

/// The nearest of `candidates` and how clearly.
fn judge_row(candidates: &[Candidate]) -> Option<(String, Verdict)> {
    let best = candidates
        .iter()
        .min_by(|a, b| a.1.total_cmp(&b.1))?
        .clone();
    if candidates.len() == 1 {
        return Some((best.0, Verdict::Alone));
    }
    let Some((_, best_high)) = best.2 else {
        return Some((best.0, Verdict::NoInterval));
    };
    let mut overlap = Vec::new();
    for c in candidates.iter().filter(|c| c.0 != best.0) {
        match c.2 {
            None => return Some((best.0, Verdict::NoInterval)),
            Some((low, _)) if low <= best_high => overlap.push(c.0.clone()),
            Some(_) => {}
        }
    }
    Some((
        best.0,
        if overlap.is_empty() {
            Verdict::Significant
        } else {
            Verdict::Overlap(overlap)
        },
    ))
}

/// The targets a (score, height) is read against: for a distance or a direction one without a
/// value; else the reference model's value, the data's and literature's.
fn targets(
    scene: &Scene,
    c: &Comparison,
    judge: Judge,
    score: &str,
    h: Option<f64>,
) -> Vec<Target> {
    let reference = reference_name(scene);
    match judge {
        Judge::Distance => vec![Target {
            label: if score == "data_l2" {
                "the reference data (0)".into()
            } else {
                format!("{} (0)", reference.unwrap_or_default())
            },
            value: None,
        }],
        Judge::Lower | Judge::Higher => vec![Target {
            label: "its direction".into(),
            value: None,
        }],
        Judge::Detail => Vec::new(),
        Judge::NearTarget => {
            let mut out = Vec::new();
            let mut add = |label: String, s: Option<&Score>| {
                if let Some(s) = s.filter(|s| s.value.is_finite()) {
                    out.push(Target {
                        label: format!("{label}: {}", cell(s)),
                        value: Some(s.value),
                    });
                }
            };
            if let Some(r) = &reference {
                add(r.clone(), c.get(r, score, h));
            }
            add("the data".into(), c.get("data", score, h));
            // Literature values of the same score only: the literature b is a measured
            // parameter, not a fit, and b_fit is read against the reference's fit instead.
            if h.is_none() {
                for s in c.scores.iter().filter(|s| {
                    s.model.starts_with("literature")
                        && s.score == score
                        && (score != "badness" || s.model.contains("DEM"))
                }) {
                    add(s.model.clone(), Some(s));
                }
            }
            out
        }
    }
}

/// The (score, height) pairs of `family` the models have, in score order: a score's per-height
/// rows are left out when it also has an overall one (the detail lists them).
fn keys(scene: &Scene, c: &Comparison, family: &str) -> Vec<(String, Option<f64>)> {
    let is_model = |m: &str| scene.models.iter().any(|x| x.name() == m);
    let mut keys: Vec<(String, Option<f64>)> = Vec::new();
    for s in c.scores.iter().filter(|s| {
        is_model(&s.model)
            && glossary::family(&s.score) == family
            && glossary::entry(&s.score).is_some_and(|e| e.judge != Judge::Detail)
    }) {
        let overall = c
            .scores
            .iter()
            .any(|o| o.score == s.score && o.height.is_none() && is_model(&o.model));
        if (s.height.is_none() || !overall)
            && !keys.iter().any(|k| {
                k.0 == s.score && k.1.map(|h| h.to_bits()) == s.height.map(|h| h.to_bits())
            })
        {
            keys.push((s.score.clone(), s.height));
        }
    }
    keys
}

/// The rows of one family.
fn rows(scene: &Scene, c: &Comparison, family: &str) -> Vec<Row> {
    let mut out = Vec::new();
    for (score, h) in keys(scene, c, family) {
        let judge = glossary::entry(&score).map_or(Judge::Detail, |e| e.judge);
        for target in targets(scene, c, judge, &score, h) {
            let target_model = target.label.split(':').next().unwrap_or("").to_string();
            let mut cells = Vec::new();
            let mut candidates = Vec::new();
            for m in &scene.models {
                let name = m.name();
                let s = c.get(name, &score, h);
                // The model a row reads against is not ranked in it.
                let own = target.value.is_some() && name == target_model;
                cells.push(s.filter(|_| !own).map(cell));
                if let Some((n, i)) = s.filter(|_| !own).and_then(|s| nearness(judge, &target, s)) {
                    candidates.push((name.to_string(), n, i));
                }
            }
            let best = judge_row(&candidates);
            out.push(Row {
                score: score.clone(),
                height: h,
                target,
                cells,
                best,
            });
        }
    }
    out
}

/// The verdict in words.
fn verdict_text(v: &Verdict) -> String {
    match v {
        Verdict::Significant => "yes: intervals apart".into(),
        Verdict::Overlap(names) => format!("no: overlaps {}", names.join(", ")),
        Verdict::NoInterval => "not judged: no interval".into(),
        Verdict::Alone => "only model scored".into(),
    }
}

/// The first clause of a score's direction ("lower is better").
fn short_direction(score: &str) -> String {
    glossary::entry(score).map_or(String::new(), |e| {
        e.direction.split(';').next().unwrap_or("").to_string()
    })
}

/// A family's sentence from its rows.
fn sentence(rows: &[Row]) -> String {
    let mut counts: Vec<(String, usize, usize)> = Vec::new();
    for r in rows {
        if let Some((m, v)) = &r.best {
            match counts.iter_mut().find(|c| &c.0 == m) {
                Some(c) => {
                    c.1 += 1;
                    c.2 += usize::from(*v == Verdict::Significant);
                }
                None => counts.push((m.clone(), 1, usize::from(*v == Verdict::Significant))),
            }
        }
    }
    counts.sort_by_key(|c| std::cmp::Reverse(c.1));
    let n = rows.len();
    let judged: usize = counts.iter().map(|c| c.1).sum();
    let alone = rows
        .iter()
        .all(|r| matches!(r.best, Some((_, Verdict::Alone))));
    let mut text = match counts.as_slice() {
        [(m, k, _)] if alone && *k == n => format!(
            "**{m}** is the only model scored here: the numbers say how near it is, with no rival to rank it against."
        ),
        [] => "No model could be ranked: no model has a number here.".to_string(),
        [(m, k, sig)] if *k == n => format!(
            "**{m}** is nearest in {} ({sig} of {} significant given the 95 % intervals).",
            match n {
                1 => "the one comparison".to_string(),
                2 => "both comparisons".to_string(),
                _ => format!("all {n} comparisons"),
            },
            if n == 1 { "it" } else { "them" }
        ),
        _ => format!(
            "Nearest: {} of {judged} comparisons.",
            counts
                .iter()
                .map(|(m, k, sig)| format!("**{m}** in {k} ({sig} significant)"))
                .collect::<Vec<_>>()
                .join(", ")
        ),
    };
    let mut directions: Vec<String> = Vec::new();
    for r in rows {
        let d = format!("`{}`: {}", r.score, short_direction(&r.score));
        if !directions.contains(&d) {
            directions.push(d);
        }
    }
    text.push_str(&format!(" Which way is better: {}.", directions.join("; ")));
    text
}

/// The table of one family's rows: a column per model that has any.
fn table(scene: &Scene, rows: &[Row]) -> Block {
    let used: Vec<usize> = (0..scene.models.len())
        .filter(|&m| rows.iter().any(|r| r.cells[m].is_some()))
        .collect();
    let heights = rows.iter().any(|r| r.height.is_some());
    let mut head = vec!["score".to_string()];
    if heights {
        head.push("height [d]".into());
    }
    head.push("read against".into());
    head.extend(used.iter().map(|&m| scene.models[m].name().to_string()));
    head.push("nearest".into());
    head.push("significant?".into());
    let body = rows
        .iter()
        .map(|r| {
            let mut row = vec![format!("`{}`", r.score)];
            if heights {
                row.push(r.height.map_or(String::new(), number::short));
            }
            row.push(r.target.label.clone());
            row.extend(
                used.iter()
                    .map(|&m| r.cells[m].clone().unwrap_or_else(|| "-".into())),
            );
            match &r.best {
                Some((m, v)) => {
                    row.push(format!("**{m}**"));
                    row.push(verdict_text(v));
                }
                None => {
                    row.push("-".into());
                    row.push("-".into());
                }
            }
            row
        })
        .collect();
    Block::Table(head, body)
}

/// A family's extra sentence where its numbers are easily misread.
fn caveat(scene: &Scene, c: &Comparison, family: &str) -> Option<String> {
    let reference = reference_name(scene)?;
    let config = scene.models.iter().find(|m| m.name() == reference)?;
    match family {
        "b fitted from the mean flow" => {
            let fitted = c.get(&reference, "b_fit", None)?.value;
            let given = config.nominal_b();
            (fitted.is_finite() && given.is_finite()).then(|| {
                format!(
                    "The reference {reference} was given b = {} d and its own profiles fit b = {} d: `b_fit` is what the fit of sigma^2 = 2 b z + c reads from profiles cut by the walls and shaped by the orifice, not the model's parameter, so a model is nearest when its `b_fit` is near {reference}'s.",
                    number::short(given),
                    number::sig(fitted, 3)
                )
            })
        }
        "Mixing" => c
            .get(&reference, "interface_thickness", None)
            .filter(|s| !s.value.is_finite())
            .map(|_| {
                format!(
                    "The reference {reference} advects sharp interfaces and predicts no thickness, so the particle models are ranked by the scores' direction alone."
                )
            }),
        _ => None,
    }
}

/// The opening, family by family.
pub fn answer(scene: &Scene, c: &Comparison) -> Answer {
    let mut families = Vec::new();
    let mut tally: Vec<(String, usize, usize)> = Vec::new();
    let mut total = 0;
    for family in FAMILY_ORDER.iter().chain(["Other"].iter()) {
        let rows = rows(scene, c, family);
        if rows.is_empty() {
            continue;
        }
        total += rows.len();
        for r in &rows {
            if let Some((m, v)) = &r.best {
                let sig = usize::from(*v == Verdict::Significant);
                match tally.iter_mut().find(|t| &t.0 == m) {
                    Some(t) => {
                        t.1 += 1;
                        t.2 += sig;
                    }
                    None => tally.push((m.clone(), 1, sig)),
                }
            }
        }
        let mut text = sentence(&rows);
        if let Some(extra) = caveat(scene, c, family) {
            text.push(' ');
            text.push_str(&extra);
        }
        families.push((family.to_string(), text, table(scene, &rows)));
    }
    tally.sort_by_key(|t| std::cmp::Reverse(t.1));
    Answer {
        families,
        tally,
        rows: total,
    }
}
