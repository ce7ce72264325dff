//! What every score means, its unit, which way is better and how the report's answer judges
//! it: said once, beside the score, instead of on every row.

/// How the answer ranks the models on a score.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Judge {
    /// A distance from a target (0 = the model agrees): lower is better.
    Distance,
    /// A value read against targets (the reference model's, the data's, literature's): nearer
    /// is better.
    NearTarget,
    /// Lower is better, with no target.
    Lower,
    /// Higher is better, with no target.
    Higher,
    /// Reported only, not ranked (a setting's by-product, a cost, a start value).
    Detail,
}

/// One score's entry.
#[derive(Debug, Clone, Copy)]
pub struct Entry {
    /// Score name as in `scores.csv`.
    pub score: &'static str,
    /// Family heading it is reported under.
    pub family: &'static str,
    /// Unit ("" for a pure number).
    pub unit: &'static str,
    /// How the answer ranks it.
    pub judge: Judge,
    /// Which way is better, in a few words.
    pub direction: &'static str,
    /// What it measures.
    pub meaning: &'static str,
}

/// Family headings, in report order (that of the score families).
pub const FAMILY_ORDER: [&str; 10] = [
    "Mean flow",
    "b fitted from the mean flow",
    "Mass flow",
    "Diffusion",
    "Mixing",
    "Packing",
    "Streamlines",
    "Velocity and temperature maps",
    "Residence",
    "Cost",
];

/// Every score the families write.
pub const GLOSSARY: [Entry; 26] = [
    Entry {
        score: "mean_flow_l2",
        family: "Mean flow",
        unit: "",
        judge: Judge::Distance,
        direction: "lower is better; 0 when the expected profiles agree",
        meaning: "Relative L2 distance of the model's expected flux-normalised v_z(x) from the reference model's at one height, with the replicas' noise subtracted (debiased), so its interval reaches 0 when the models agree",
    },
    Entry {
        score: "data_l2",
        family: "Mean flow",
        unit: "",
        judge: Judge::Distance,
        direction: "lower is better; 0 when the model matches the data",
        meaning: "The same distance from the reference data's profile",
    },
    Entry {
        score: "data_chi2",
        family: "Mean flow",
        unit: "",
        judge: Judge::Lower,
        direction: "lower is better; about 1 or less when the model lies within the data's errors",
        meaning: "Reduced chi-squared of the model's expected profile against the data's standard errors (v_se) and the replica mean's, per height",
    },
    Entry {
        score: "b_fit",
        family: "b fitted from the mean flow",
        unit: "d",
        judge: Judge::NearTarget,
        direction: "nearer the reference's fitted b is better",
        meaning: "The diffusion length b read from the mean flow: the constant b whose kinematic profiles on this silo (walls and orifice included; exact in a box or a cylinder, finite volumes on a hopper's or funnel's walls) are nearest the model's in least squares over the heights below the plug flow, and per height the b of that height alone (a disc orifice: sigma^2 = 2 b z + c). The CKM at b reports b; a model whose b grows with height or whose flow starts narrower than the orifice reads between its values",
    },
    Entry {
        score: "flow_index",
        family: "Mass flow",
        unit: "",
        judge: Judge::NearTarget,
        direction: "nearer the reference's is better; 1 in mass flow, near 0 in funnel flow",
        meaning: "The mass-flow index at one height: the mean flux-normalised v_z of the profile's bins within 1.5 d of the walls (of the section at that height: a hopper's inclined walls) over that within 1.5 d of the orifice's centre, replica by replica",
    },
    Entry {
        score: "residence_l2",
        family: "Residence",
        unit: "",
        judge: Judge::Distance,
        direction: "lower is better; 0 when the median residences agree",
        meaning: "Relative L2 distance of the model's median residence (drained volume until a released particle leaves) by release radius from the reference's, per release height and replica; the reactor's question: how long a pebble stays against where it starts",
    },
    Entry {
        score: "b_p",
        family: "Diffusion",
        unit: "d",
        judge: Judge::NearTarget,
        direction: "nearer the data is better",
        meaning: "Particle diffusion length by the literature's rule (Choi et al. 2004): half the slope of the lateral variance of displacement against the drop at which each particle first reaches it, the mean of its start cell removed",
    },
    Entry {
        score: "b_p_cell",
        family: "Diffusion",
        unit: "d",
        judge: Judge::NearTarget,
        direction: "nearer the data is better",
        meaning: "Particle diffusion length by the cell rule: half the slope of the lateral variance of fixed-time snapshots, regressed within each start cell on start x and drop, against distance dropped (removes the part of the diffusion that correlates with the drop: lower than b_p in a DEM)",
    },
    Entry {
        score: "b_p_ratio",
        family: "Diffusion",
        unit: "",
        judge: Judge::NearTarget,
        direction: "nearer the literature's 0.0024 to 0.0025 is better",
        meaning: "First-passage b_p over the model's b: how much particles diffuse compared with how wide the mean flow spreads (DEM and experiments: about 1/400)",
    },
    Entry {
        score: "interface_thickness",
        family: "Mixing",
        unit: "d",
        judge: Judge::Lower,
        direction: "lower is sharper (less mixing); in experiments layers stay sharp over long drops",
        meaning: "Mean over interfaces and 1 d columns of the RMS distance from the interface of the particles on its wrong side",
    },
    Entry {
        score: "layers_distinguishable",
        family: "Mixing",
        unit: "",
        judge: Judge::Higher,
        direction: "higher is better; 1 when every interface stays distinguishable",
        meaning: "Fraction of interfaces thinner than half a layer in every column",
    },
    Entry {
        score: "badness",
        family: "Packing",
        unit: "",
        judge: Judge::NearTarget,
        direction: "lower means fewer overlaps; DEM's value is the physical mark",
        meaning: "Packing badness B = (1/p) sum of (overlap / d)^2 over overlapping pairs, at the end",
    },
    Entry {
        score: "close_pairs",
        family: "Packing",
        unit: "per particle",
        judge: Judge::Lower,
        direction: "lower is better",
        meaning: "Pairs closer than 0.99 d per particle, at the end",
    },
    Entry {
        score: "g_max_below_0.99",
        family: "Packing",
        unit: "",
        judge: Judge::Lower,
        direction: "lower is better; 0 for no overlaps",
        meaning: "Largest g(r) below contact (0.99 d), at the end",
    },
    Entry {
        score: "kept",
        family: "Packing",
        unit: "",
        judge: Judge::Detail,
        direction: "no better way: it shows how much the packing rearranged",
        meaning: "Fraction of the start's neighbour pairs (closer than 1.2 d) still neighbours at the end",
    },
    Entry {
        score: "solid_fraction",
        family: "Packing",
        unit: "",
        judge: Judge::Detail,
        direction: "no better way: compare with the start",
        meaning: "Solid fraction 2 d or more from walls, floor and free surface, at the end",
    },
    Entry {
        score: "badness_start",
        family: "Packing",
        unit: "",
        judge: Judge::Detail,
        direction: "the starting packing's, for comparison",
        meaning: "Badness B of the starting packing",
    },
    Entry {
        score: "close_pairs_start",
        family: "Packing",
        unit: "per particle",
        judge: Judge::Detail,
        direction: "the starting packing's, for comparison",
        meaning: "Close pairs of the starting packing",
    },
    Entry {
        score: "solid_fraction_start",
        family: "Packing",
        unit: "",
        judge: Judge::Detail,
        direction: "the starting packing's, for comparison",
        meaning: "Solid fraction of the starting packing",
    },
    Entry {
        score: "parabola_spread",
        family: "Streamlines",
        unit: "",
        judge: Judge::Detail,
        direction: "0 for exact parabolas; not ranked, as it depends on how far the paths reach (near the orifice no path is a parabola)",
        meaning: "Relative spread of (x - x_h)^2 / z along the mean paths: how far they are from parabolas through the orifice centre x_h",
    },
    Entry {
        score: "streamline_distance",
        family: "Streamlines",
        unit: "d",
        judge: Judge::Distance,
        direction: "lower is better; 0 when the mean paths coincide",
        meaning: "Mean |x - x_ref| between the model's and the reference's mean paths (a particle model's stitched from every particle's displacement over the run, the CKM's its streamlines), every path cut to the common length (the shortest any model reaches from the seed, where most of the particles about its path are still in the silo)",
    },
    Entry {
        score: "velocity_map_l2",
        family: "Velocity and temperature maps",
        unit: "",
        judge: Judge::Distance,
        direction: "lower is better; 0 when the expected v_z maps agree",
        meaning: "Relative L2 distance over the map's cells of the model's expected v_z (in units of the mean descent speed) from the reference model's, with the replicas' noise subtracted, over the cells every replica of both fills",
    },
    Entry {
        score: "temperature_slope",
        family: "Velocity and temperature maps",
        unit: "",
        judge: Judge::Detail,
        direction: "not ranked: no measurement of it exists (the thesis's Fig. 12 shows it for its spot model)",
        meaning: "Slope of ln std(v_x) against ln v_z over the map's cells: how the granular temperature grows with the flow (0.5 for independent hops of one size, as the void model's)",
    },
    Entry {
        score: "temperature_linear_slope",
        family: "Velocity and temperature maps",
        unit: "",
        judge: Judge::NearTarget,
        direction: "nearer Choi's 0.2 is better, loosely (he measured it above the orifice, varying the orifice)",
        meaning: "Straight-line slope of std(v_x) against v_z over the map's cells",
    },
    Entry {
        score: "cpu_seconds",
        family: "Cost",
        unit: "s",
        judge: Judge::Detail,
        direction: "lower is cheaper",
        meaning: "CPU seconds of all the model's replicas together",
    },
    Entry {
        score: "b",
        family: "b fitted from the mean flow",
        unit: "d",
        judge: Judge::Detail,
        direction: "a literature value to read b_fit against",
        meaning: "The kinematic b measured in experiments",
    },
];

/// The entry of `score`, if the glossary has it.
pub fn entry(score: &str) -> Option<&'static Entry> {
    GLOSSARY.iter().find(|e| e.score == score)
}

/// The family heading `score` is reported under ("Other" for a score the glossary lacks).
pub fn family(score: &str) -> &'static str {
    entry(score).map_or("Other", |e| e.family)
}

/// `text` with the unit of `score` after it ("0.16 d"), when it has one.
pub fn with_unit(score: &str, text: &str) -> String {
    match entry(score).map_or("", |e| e.unit) {
        "" => text.to_string(),
        unit => format!("{text} {unit}"),
    }
}
