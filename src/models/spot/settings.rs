//! The spot model's scene settings: the `[[model]] type = "spot"` table and its validation
//! into a [`SpotConfig`], one function per group of choices (packing, mode, walk, influence,
//! timing, walls, relaxation). The groups are checked in a fixed order, so a table with
//! several mistakes always reports the same one first.

use super::influence::{CUTOFF_SIGMAS_RANGE, DEFAULT_CUTOFF_SIGMAS};
use super::walk::{Calibration, HeightScale, Walk, WalkKind};
use super::{
    Influence, Packing, RelaxConfig, Relaxation, Schedule, SpotConfig, SpotModel, SpotWalk, Timing,
    WallRule,
};
use crate::budget::{Footprint, RunPlan};
use crate::error::InvalidField;
use crate::model::Model;
use crate::models::ckm::settings::{BTableSpec, b_law_from_keys};
use crate::models::void::lattice::LatticeKind;
use crate::models::void::settings::{default_regime, parse_regime};
use crate::settings::{
    ModelSettings, ModelTable, bad, choose, field, num, positive, unknown, within,
};
use crate::silo::{Orifice, Silo};
use serde::Deserialize;

/// `[[model]] type = "spot"`.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SpotSpec {
    /// Name in outputs; defaults to the type, numbered if repeated.
    pub name: Option<String>,
    /// Initial packing: a lattice, `fcc001` (default), `fcc111`, `bcc001`, `triangular` (2D),
    /// or `random` (a loose fill compacted by gravity-like relaxation).
    #[serde(default = "default_packing")]
    pub packing: String,
    /// Spot radius r_s (d).
    pub radius: f64,
    /// Excess volume a spot carries (particle volumes).
    pub alpha: f64,
    /// Spots enter every kappa steps.
    #[serde(default = "default_kappa")]
    pub kappa: u64,
    /// Rise per step (d); the lattice walk rises a layer per step instead.
    pub dz: Option<f64>,
    /// `bn`, `cd`, `cbn`, `discrete` or `lattice`.
    #[serde(default = "default_walk")]
    pub walk: String,
    /// Target diffusion length b of the walk (d), at the floor when it grows with height;
    /// not used by `discrete` and `lattice`.
    pub b: Option<f64>,
    /// Growth of the walk's b with height (d of b per d of height): `b(z) = b + b_slope z`,
    /// as the CKM's; each step is calibrated to the law's integral over it.
    pub b_slope: Option<f64>,
    /// The walk's b as a table of heights instead of `b` and `b_slope`, as the CKM's (boxed:
    /// the scene's model tables stay of similar size).
    pub b_table: Option<Box<BTableSpec>>,
    /// `long-run` (default), `step-variance` (the thesis's CBN) or `thesis` (the thesis's CD radius).
    #[serde(default = "default_calibration")]
    pub calibration: String,
    /// CBN step correlation in [0, 1) (dimensionless).
    pub gamma: Option<f64>,
    /// CBN correlation length l_c (d): gamma = exp(-dz / l_c).
    pub correlation_length: Option<f64>,
    /// Discrete walk step across x (d).
    pub dx: Option<f64>,
    /// Discrete walk step across y (d).
    pub dy: Option<f64>,
    /// `step` (thesis: uniform over the ball), `bump` (smooth, compact), `cone` or
    /// `gaussian`; the cone and the Gaussian take their width from `radius`, so that their
    /// lateral second moment is the uniform ball's (the profile, b and the spot volume kept).
    #[serde(default = "default_influence")]
    pub influence: String,
    /// Range of the `bump` (d; 1.5 r_s by default) or of the `cone` (d; moment matched by
    /// default: sqrt(3/2) r_s in 3D, sqrt(5/3) r_s in 2D).
    pub cutoff: Option<f64>,
    /// The `gaussian`'s truncation in widths (dimensionless, in [2, 6]; 3 by default).
    pub cutoff_sigmas: Option<f64>,
    /// The thesis's constant occupancy phi (r_s/r_p)^3 with phi = 0.74 instead of the exact count.
    #[serde(default)]
    pub constant_occupancy: bool,
    /// `midpoint` (Rycroft et al.) or `late` (thesis: one step late).
    #[serde(default = "default_timing")]
    pub timing: String,
    /// `truncate` (Rycroft: wall buffer, moves truncated) or `incompressible` (thesis).
    #[serde(default = "default_walls")]
    pub walls: String,
    /// Wall buffer d_w (d) for `truncate`.
    #[serde(default = "default_wall_buffer")]
    pub wall_buffer: f64,
    /// `steady` or `draining`.
    #[serde(default = "default_regime")]
    pub regime: String,
    /// Particles stay put; velocity probes get their would-be displacements.
    #[serde(default)]
    pub frozen: bool,
    /// `3d`, or `2d`: spots keep to the slab's mid-plane and never move in y (thesis 4.4.4).
    #[serde(default = "default_mode")]
    pub mode: String,
    /// Packing relaxation after spot moves (Rycroft et al. 2006): `off` (default), `every`
    /// move, or `random`: each move with probability 1 / `relax_one_in`.
    #[serde(default = "default_relaxation")]
    pub relaxation: String,
    /// k of Rycroft's "1 in k" for `relaxation = "random"`.
    pub relax_one_in: Option<u32>,
    /// Fraction of each overlap a relaxation pass removes (dimensionless; Rycroft: 0.8).
    #[serde(default = "default_relax_push")]
    pub relax_push: f64,
    /// In a scene that asks only for mean flow of a frozen packing, spots retire above the
    /// highest profile height plus their range, since nothing below depends on them there
    /// (default); `false` keeps them. A moving packing keeps them always.
    #[serde(default = "default_true")]
    pub retire_early: bool,
    /// `serial` (default: spots move one after another in a shuffled order) or `stripes`
    /// (spots in horizontal stripes far enough apart move at once on the threads there are;
    /// free walks only).
    #[serde(default = "default_schedule")]
    pub schedule: String,
}

fn default_packing() -> String {
    "fcc001".into()
}
fn default_kappa() -> u64 {
    1
}
fn default_walk() -> String {
    "bn".into()
}
fn default_calibration() -> String {
    "long-run".into()
}
fn default_influence() -> String {
    "step".into()
}
fn default_timing() -> String {
    "midpoint".into()
}
fn default_walls() -> String {
    "truncate".into()
}
fn default_wall_buffer() -> f64 {
    1.0
}
fn default_mode() -> String {
    "3d".into()
}
fn default_relaxation() -> String {
    "off".into()
}
fn default_schedule() -> String {
    "serial".into()
}
fn default_relax_push() -> f64 {
    0.8
}
fn default_true() -> bool {
    true
}

impl ModelTable for SpotSpec {
    type Config = SpotConfig;

    fn validate(
        &self,
        path: &str,
        silo: &Silo,
        default_name: String,
    ) -> Result<SpotConfig, InvalidField> {
        let v = self;
        let packing = parse_packing(v, path)?;
        match (packing, silo.period_y()) {
            (Packing::Lattice(kind), Some(t)) if kind.is_3d() => {
                crate::models::void::lattice::check_whole_periods(kind, t, path)?;
            }
            (Packing::Random, Some(_)) => {
                return Err(bad(
                    field(path, "packing"),
                    "the random packing is compacted between front and back walls, which a periodic slab does not have; use a lattice packing (fcc001 fits any whole thickness)",
                ));
            }
            _ => {}
        }
        let radius = positive(field(path, "radius"), v.radius)?;
        if !(v.alpha > 0.0 && v.alpha <= 1.0) {
            return Err(bad(
                field(path, "alpha"),
                format!("must lie in (0, 1] particle volumes (got {})", v.alpha),
            ));
        }
        if v.kappa == 0 {
            return Err(bad(
                field(path, "kappa"),
                "must be at least 1 (spots enter every kappa steps)",
            ));
        }
        let planar = parse_mode(v, path, silo)?;
        // The walk's spread is calibrated per axis it moves along.
        let axes = if silo.is_3d() && !planar { 2 } else { 1 };
        let (walk, height_scale) = parse_walk(v, path, axes, silo)?;
        let influence = parse_influence(v, path, radius, if silo.is_3d() { 3 } else { 2 })?;
        let timing = parse_timing(v, path, walk)?;
        let walls = parse_walls(v, path)?;
        check_fit(v, path, silo, radius, walls, planar, influence)?;
        let regime = parse_regime(field(path, "regime"), &v.regime)?;
        let relax = parse_relaxation(v, path, walk)?;
        let schedule = parse_schedule(v, path, walk)?;
        if packing == Packing::Random && walk == SpotWalk::Lattice {
            return Err(bad(
                field(path, "packing"),
                "the lattice walk hops between lattice sites: it needs a lattice packing",
            ));
        }
        Ok(SpotConfig {
            name: v.name.clone().unwrap_or(default_name),
            field_path: path.to_string(),
            packing,
            radius,
            alpha: v.alpha,
            kappa: v.kappa,
            walk,
            height_scale,
            influence,
            // phi = 0.74 of the spot's volume over a particle's (r_p = 0.5 d), as the thesis.
            constant_occupancy: v.constant_occupancy.then(|| 0.74 * (radius / 0.5).powi(3)),
            timing,
            walls,
            regime,
            frozen: v.frozen,
            planar,
            relax,
            retire_early: v.retire_early,
            schedule,
        })
    }
}

/// `packing`: a lattice by name, or `random`.
fn parse_packing(v: &SpotSpec, path: &str) -> Result<Packing, InvalidField> {
    if v.packing == "random" {
        return Ok(Packing::Random);
    }
    LatticeKind::parse(&v.packing)
        .map(Packing::Lattice)
        .ok_or_else(|| {
            unknown(
                field(path, "packing"),
                "packing",
                &v.packing,
                &["fcc001", "fcc111", "bcc001", "triangular", "random"],
            )
        })
}

/// `mode`: whether the spots keep to the mid-plane of a quasi-2D slot silo (`2d`).
fn parse_mode(v: &SpotSpec, path: &str, silo: &Silo) -> Result<bool, InvalidField> {
    match v.mode.as_str() {
        "3d" => Ok(false),
        "2d" if silo.is_3d() && matches!(silo.orifice(), Orifice::Slot { .. }) => Ok(true),
        "2d" if silo.is_3d() => Err(bad(
            field(path, "mode"),
            "2d mode is the quasi-2D slot silo: the orifice must be a slot",
        )),
        "2d" => Err(bad(
            field(path, "mode"),
            "2d mode runs in a 3D slab: give silo.thickness (the thesis used 2 r_s)",
        )),
        other => Err(unknown(field(path, "mode"), "mode", other, &["3d", "2d"])),
    }
}

/// `walk` with its step (`dz`), its kind's parameters, its target `b` and `calibration`
/// over `axes` horizontal axes; or the lattice walk, which has none of these.
fn parse_walk(
    v: &SpotSpec,
    path: &str,
    axes: usize,
    silo: &Silo,
) -> Result<(SpotWalk, Option<HeightScale>), InvalidField> {
    // Checked even for the lattice walk, which ignores it, so a misspelling never passes.
    let calibration = choose(
        field(path, "calibration"),
        "calibration",
        &v.calibration,
        &[
            ("long-run", Calibration::LongRun),
            ("step-variance", Calibration::StepVariance),
            ("thesis", Calibration::Thesis),
        ],
    )?;
    if v.walk == "lattice" {
        refuse_height_law(v, path, "the lattice walk's spread is its lattice's")?;
        return Ok((SpotWalk::Lattice, None));
    }
    let dz = positive(
        field(path, "dz"),
        v.dz.ok_or_else(|| bad(field(path, "dz"), "missing: the rise per step in d"))?,
    )?;
    // Below 1e-4 d a spot takes millions of steps to cross a particle; above the silo's
    // height it leaves in one.
    within(field(path, "dz"), dz, (1e-4, silo.height()), " d")?;
    let kind = match v.walk.as_str() {
        "bn" => WalkKind::Bn,
        "cd" => WalkKind::Cd,
        "cbn" => WalkKind::Cbn {
            gamma: cbn_gamma(v, path, dz)?,
        },
        "discrete" => WalkKind::Discrete {
            dx: positive(
                field(path, "dx"),
                v.dx.ok_or_else(|| {
                    bad(
                        field(path, "dx"),
                        "missing: the discrete walk's step across x in d",
                    )
                })?,
            )?,
            dy: v.dy.map_or(Ok(0.0), |d| positive(field(path, "dy"), d))?,
        },
        other => {
            return Err(unknown(
                field(path, "walk"),
                "walk",
                other,
                &["bn", "cd", "cbn", "discrete", "lattice"],
            ));
        }
    };
    if let WalkKind::Discrete { dx, dy } = kind {
        within(
            field(path, "dx"),
            dx,
            (0.0, silo.width()),
            " d (the silo's width)",
        )?;
        let across = silo.thickness().unwrap_or(0.0);
        within(
            field(path, "dy"),
            dy,
            (0.0, across),
            " d (the silo's thickness)",
        )?;
    }
    // The discrete walk's spread is its steps dx, dy; b = 1 only fills scales it never uses.
    if let WalkKind::Discrete { .. } = kind {
        refuse_height_law(v, path, "the discrete walk's spread is its dx and dy")?;
        return Ok((
            SpotWalk::Free(Walk::calibrated(kind, 1.0, dz, calibration, axes)),
            None,
        ));
    }
    if v.b.is_none() && v.b_table.is_none() {
        return Err(bad(
            field(path, "b"),
            "missing: the walk's target diffusion length in d (or b_table)",
        ));
    }
    let law = b_law_from_keys(path, silo, v.b, v.b_slope, v.b_table.as_deref())?;
    let walk = Walk::calibrated(kind, law.at(0.0), dz, calibration, axes);
    let scale = HeightScale::new(law, &walk, calibration);
    Ok((SpotWalk::Free(walk), scale))
}

/// Refuses `b_slope` and `b_table` for a walk whose spread is not set by b (`why`).
fn refuse_height_law(v: &SpotSpec, path: &str, why: &str) -> Result<(), InvalidField> {
    for (key, given) in [
        ("b_slope", v.b_slope.is_some()),
        ("b_table", v.b_table.is_some()),
    ] {
        if given {
            return Err(bad(
                field(path, key),
                format!(
                    "a b growing with height needs a walk calibrated to b (bn, cd or cbn): {why}"
                ),
            ));
        }
    }
    Ok(())
}

/// The CBN walk's step correlation: `gamma`, or `exp(-dz / correlation_length)`.
fn cbn_gamma(v: &SpotSpec, path: &str, dz: f64) -> Result<f64, InvalidField> {
    let gamma = match (v.gamma, v.correlation_length) {
        (Some(_), Some(_)) => {
            return Err(bad(
                field(path, "correlation_length"),
                "give gamma or correlation_length, not both",
            ));
        }
        (Some(g), None) => g,
        (None, Some(l)) => (-dz / positive(field(path, "correlation_length"), l)?).exp(),
        (None, None) => {
            return Err(bad(
                field(path, "gamma"),
                "missing: a cbn walk needs gamma or correlation_length",
            ));
        }
    };
    if !(0.0..1.0).contains(&gamma) {
        return Err(bad(
            field(path, "gamma"),
            format!("must lie in [0, 1) (got {gamma})"),
        ));
    }
    Ok(gamma)
}

/// `influence` (with the bump's or the cone's `cutoff`, the gaussian's `cutoff_sigmas`) in
/// `dims` dimensions, and whether `constant_occupancy` may go with it.
fn parse_influence(
    v: &SpotSpec,
    path: &str,
    radius: f64,
    dims: usize,
) -> Result<Influence, InvalidField> {
    let refuse = |key: &str, why: &str| Err(bad(field(path, key), why));
    match (v.influence.as_str(), v.cutoff, v.cutoff_sigmas) {
        ("step" | "bump" | "cone", _, Some(_)) => {
            return refuse(
                "cutoff_sigmas",
                "only the gaussian influence is cut at a number of widths",
            );
        }
        ("step", Some(_), _) => {
            return refuse(
                "cutoff",
                "the step influence ends at its radius; cutoff sets the range of a bump or a cone",
            );
        }
        ("gaussian", Some(_), _) => {
            return refuse(
                "cutoff",
                "the gaussian's range is cutoff_sigmas times its width, which radius sets",
            );
        }
        _ => {}
    }
    let influence = match v.influence.as_str() {
        "step" => Influence::Step,
        "bump" => Influence::Bump {
            cutoff: positive(field(path, "cutoff"), v.cutoff.unwrap_or(1.5 * radius))?,
        },
        "cone" => match v.cutoff {
            Some(range) => Influence::Cone {
                range: positive(field(path, "cutoff"), range)?,
            },
            None => Influence::cone_matched(radius, dims),
        },
        "gaussian" => {
            let q = v.cutoff_sigmas.unwrap_or(DEFAULT_CUTOFF_SIGMAS);
            within(
                field(path, "cutoff_sigmas"),
                q,
                CUTOFF_SIGMAS_RANGE,
                " widths",
            )?;
            Influence::gaussian_matched(radius, dims, q)
        }
        other => {
            return Err(unknown(
                field(path, "influence"),
                "influence",
                other,
                &["step", "bump", "cone", "gaussian"],
            ));
        }
    };
    if v.constant_occupancy && influence != Influence::Step {
        return Err(bad(
            field(path, "constant_occupancy"),
            "the thesis's constant occupancy is defined for the step influence only",
        ));
    }
    Ok(influence)
}

/// `timing`, which the lattice walk allows only at the midpoint.
fn parse_timing(v: &SpotSpec, path: &str, walk: SpotWalk) -> Result<Timing, InvalidField> {
    let timing = choose(
        field(path, "timing"),
        "timing",
        &v.timing,
        &[("midpoint", Timing::Midpoint), ("late", Timing::Late)],
    )?;
    if timing == Timing::Late && walk == SpotWalk::Lattice {
        return Err(bad(
            field(path, "timing"),
            "the lattice walk moves its particle with its own move (midpoint); one step late, a spot leaving the surface would find its last site still full",
        ));
    }
    Ok(timing)
}

/// `schedule`; the lattice walk moves serially (its spots queue behind each other on sites).
fn parse_schedule(v: &SpotSpec, path: &str, walk: SpotWalk) -> Result<Schedule, InvalidField> {
    let schedule = choose(
        field(path, "schedule"),
        "schedule",
        &v.schedule,
        &[("serial", Schedule::Serial), ("stripes", Schedule::Stripes)],
    )?;
    if schedule == Schedule::Stripes && walk == SpotWalk::Lattice {
        return Err(bad(
            field(path, "schedule"),
            "the lattice walk's spots queue behind each other on the lattice's sites, which stripes moving at once would not see; use schedule = \"serial\"",
        ));
    }
    Ok(schedule)
}

/// `walls`, with `wall_buffer` for `truncate`.
fn parse_walls(v: &SpotSpec, path: &str) -> Result<WallRule, InvalidField> {
    match v.walls.as_str() {
        "truncate" => Ok(WallRule::Truncate {
            // A zero buffer is allowed (spot centres may reach the walls); a negative is not.
            buffer: positive(field(path, "wall_buffer"), v.wall_buffer).or_else(|e| {
                if v.wall_buffer == 0.0 {
                    Ok(0.0)
                } else {
                    Err(e)
                }
            })?,
        }),
        "incompressible" => Ok(WallRule::Incompressible),
        other => Err(unknown(
            field(path, "walls"),
            "walls",
            other,
            &["truncate", "incompressible"],
        )),
    }
}

/// The spot, its wall margin and its influence must fit the silo: a spot wider than the room
/// between the wall buffers covers the whole silo and measures nothing (a radius of 50 d in a
/// 20 d silo runs and fits b = -0.08 d).
fn check_fit(
    v: &SpotSpec,
    path: &str,
    silo: &Silo,
    radius: f64,
    walls: WallRule,
    planar: bool,
    influence: Influence,
) -> Result<(), InvalidField> {
    // Incompressible spots keep a radius from the walls: the model's own check at setup
    // (before the packing is built) refuses the silo that cannot hold one.
    let WallRule::Truncate { buffer } = walls else {
        return Ok(());
    };
    let mut extents = vec![("width", silo.width())];
    // A periodic thickness has no walls to fit between (the spot overlaps its images).
    if let (Some(t), false, false) = (silo.thickness(), planar, silo.periodic_y()) {
        extents.push(("thickness", t));
    }
    for (what, extent) in extents {
        if 2.0 * (radius + buffer) > extent {
            let (name, with) = if buffer > 0.0 {
                (
                    if 2.0 * buffer >= extent {
                        "wall_buffer"
                    } else {
                        "radius"
                    },
                    format!(" with its wall buffer of {buffer} d on each side"),
                )
            } else {
                ("radius", String::new())
            };
            return Err(bad(
                field(path, name),
                format!(
                    "a spot of radius {} d{with} does not fit the silo's {what} of {} d",
                    num(radius),
                    num(extent)
                ),
            ));
        }
    }
    let range = influence.extent(radius);
    if influence != Influence::Step && !(range >= 0.5 * radius && range <= silo.width()) {
        return Err(bad(
            field(path, influence.extent_key()),
            format!(
                "the influence's range, {} d, must lie between half the radius ({} d) and the silo's width ({} d)",
                num(range),
                num(0.5 * radius),
                num(silo.width())
            ),
        ));
    }
    let _ = v;
    Ok(())
}

/// `relaxation` with `relax_one_in` and `relax_push`; relaxation needs particles that move
/// freely, so neither a frozen packing nor the lattice walk.
fn parse_relaxation(v: &SpotSpec, path: &str, walk: SpotWalk) -> Result<RelaxConfig, InvalidField> {
    let when = match (v.relaxation.as_str(), v.relax_one_in) {
        ("off", None) => Relaxation::Off,
        ("every", None) => Relaxation::Every,
        ("random", Some(k)) if k >= 1 => Relaxation::OneIn(k),
        ("random", Some(_)) => {
            return Err(bad(
                field(path, "relax_one_in"),
                "must be at least 1 (1 relaxes every move)",
            ));
        }
        ("random", None) => {
            return Err(bad(
                field(path, "relax_one_in"),
                "missing: relaxation = \"random\" relaxes 1 in relax_one_in moves",
            ));
        }
        ("off" | "every", Some(_)) => {
            return Err(bad(
                field(path, "relax_one_in"),
                "only meaningful with relaxation = \"random\"",
            ));
        }
        (other, _) => {
            return Err(unknown(
                field(path, "relaxation"),
                "relaxation",
                other,
                &["off", "every", "random"],
            ));
        }
    };
    if !(v.relax_push > 0.0 && v.relax_push <= 1.0) {
        return Err(bad(
            field(path, "relax_push"),
            format!(
                "must lie in (0, 1]: the fraction of an overlap removed (got {})",
                v.relax_push
            ),
        ));
    }
    if when != Relaxation::Off && v.frozen {
        return Err(bad(
            field(path, "relaxation"),
            "a frozen packing does not move, so there is nothing to relax",
        ));
    }
    if when != Relaxation::Off && walk == SpotWalk::Lattice {
        return Err(bad(
            field(path, "relaxation"),
            "the lattice walk needs its particles on lattice sites, which relaxation moves them off",
        ));
    }
    Ok(RelaxConfig {
        when,
        push: v.relax_push,
    })
}

impl ModelSettings for SpotConfig {
    fn name(&self) -> &str {
        &self.name
    }

    /// The free walk's long-run b, or the lattice's geometric b for the lattice walk.
    fn nominal_b(&self) -> f64 {
        match self.walk {
            SpotWalk::Free(w) => w.b_long_run(),
            SpotWalk::Lattice => match self.packing {
                Packing::Lattice(kind) => kind.b_geometric(),
                // Refused at validation: the lattice walk needs a lattice.
                Packing::Random => f64::NAN,
            },
        }
    }

    fn build(&self) -> Box<dyn Model> {
        Box::new(SpotModel::new(self.clone()))
    }

    /// The packing (lattice sites or a random fill), the cell list one influence range wide,
    /// and the spots in flight moving the particles in their range each step
    /// ([`super::estimate::footprint`]).
    fn footprint(&self, silo: &Silo, plan: &RunPlan) -> Result<Footprint, InvalidField> {
        super::estimate::footprint(self, silo, plan)
    }

    fn threaded(&self) -> bool {
        self.schedule == Schedule::Stripes
    }
}
