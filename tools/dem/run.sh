#!/usr/bin/env bash
# The DEM reference of comparisons/dem-silo.toml, from scratch: installs Debian's LAMMPS if it
# is missing, builds the initial packing, runs the steady drainage of tools/dem/silo.in in a
# scratch folder, and writes the committed sample (tools/dem/subsample.py) with its
# provenance to data/dem-silo/ (or the folder given as $1). About 13 minutes on one core.
# With HALF_ANGLE (degrees) the silo is a wedge hopper 30 d wide whose walls end at the slot's
# edges (data/dem-wedge-<angle>/ by default; comparisons/hopper-<angle>.toml). With FUNNEL=1 it
# is the reactor's funnel of comparisons/pebble-bed.toml, walled all round (data/dem-funnel/).
#
#   bash tools/dem/run.sh [OUT]
#   HALF_ANGLE=30 bash tools/dem/run.sh [OUT]  # the wedge hopper
#   FUNNEL=1 bash tools/dem/run.sh [OUT]       # the funnel
#   DEM_WORK=DIR bash tools/dem/run.sh [OUT]   # sample an earlier run in DIR (its dump/ and
#                                              # log.lammps) instead of running again
set -euo pipefail
here="$(cd "$(dirname "$0")" && pwd)"
root="$(cd "$here/../.." && pwd)"
funnel=0 lift=65 zcut=50
floor_text="thickness 4 d periodic in
  y, a rough floor of frozen d = 1 particles (top at z = 0) with a 6 d slot centred on x = WIDTH2 d"
if [ -n "${FUNNEL:-}" ]; then
    # Axis at x = y = 8 d; five refill lanes on a circle of radius 3.5 d keep the lifted jet
    # (within 2.8 d of the axis) inside the cylinder (silo.in); lifted 45 d from z = -3 d, about
    # 12 d above the surface.
    width=16 lane=3.5 lanes=5 funnel=1 lift=45 zcut=33
    # Residence times at 22 d need a long window: about 125 tau for the centre to drain.
    funnel_window=200
    shape_args=(--funnel --radius 8 --half-angle 30 --outlet-radius 3 --outlet-length 3 --top 70)
    out="${1:-$root/data/dem-funnel}"
    walls="the pebble-bed reactor's funnel: a cylinder of radius 8 d over a cone at 30 degrees to the vertical into an outlet tube of radius 3 d and length 3 d (axis at x = y = 8 d), walled by rings of frozen d = 1 particles whose surfaces lie on the walls (make_packing.py --funnel)"
    floor_text="no periodic boundary; the tube is open at its bottom (z = 0), plugged by frozen
  particles while the packing settles"
elif [ -n "${HALF_ANGLE:-}" ]; then
    width=30 lane=7.5 lanes=3 shape_args=(--width 30 --half-angle "$HALF_ANGLE")
    out="${1:-$root/data/dem-wedge-$HALF_ANGLE}"
    walls="a wedge hopper: W = 30 d across x, rough walls of frozen d = 1 particles inclined at ${HALF_ANGLE} degrees to the vertical from the slot's edges up to where they meet frictional flat walls at x = 0 and 30 d (make_packing.py --width 30 --half-angle ${HALF_ANGLE})"
else
    width=40 lane=7.5 lanes=5 shape_args=()
    out="${1:-$root/data/dem-silo}"
    walls="W = 40 d across x (frictional flat walls at x = 0 and 40 d)"
fi
if ! command -v lmp >/dev/null; then
    apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq lammps
fi
settle=15 transient=40 window=${funnel_window:-100} every=0.5 seed=4242 keep=4
if [ -n "${DEM_WORK:-}" ]; then
    work="$DEM_WORK"
else
    work="$(mktemp -d)"
    trap 'rm -rf "$work"' EXIT
    mkdir -p "$work/dump"
    python3 "$here/make_packing.py" --out "$work/silo.data" "${shape_args[@]}"
    (cd "$work" && lmp -in "$here/silo.in" -log log.lammps -screen none \
        -var settle $settle -var transient $transient -var window $window -var every $every \
        -var seed $seed -var width $width -var lane $lane -var lanes $lanes \
        -var funnel $funnel -var lift $lift)
fi
wall="$(sed -n 's/^Total wall time: //p' "$work/log.lammps" | tail -1)"
# The window as dumped: a run LAMMPS stopped (a lost particle) holds less than was asked.
dumps="$(ls "$work"/dump/dump.*.txt | wc -l)"
dumped="$(python3 -c "print(($dumps - 1) * $every)")"
stopped="$(grep -m1 '^ERROR' "$work/log.lammps" || true)"
if [ -n "$stopped" ]; then
    stopped_note=" (of ${window} tau asked: LAMMPS stopped the run with \"${stopped}\", a particle thrown out through the top of the box by a refill band landing on falling ones high above the packing; the sample holds the window up to it)"
else
    stopped_note=""
fi
# Flowing particles: the atoms of type 1 in the initial packing (the floor and plug are 2, 3).
flowing="$(awk '/^Atoms/ {on = 1; next} on && NF == 7 && $2 == 1 {n++} END {print n}' "$work/silo.data")"
mkdir -p "$out"
rm -f "$out"/dump.*.gz
python3 "$here/subsample.py" "$work/dump" "$out" --every $keep --zcut $zcut --digits 3
floor_text=${floor_text//WIDTH2/$(python3 -c "print($width/2)")}
if [ "$funnel" = 1 ]; then
    lanes_text="in 5 lanes on a circle of radius ${lane} d about the axis, taken 144 degrees apart in turn"
else
    lanes_text="in ${lanes} lanes ${lane} d apart across the width"
fi
version="$(lmp -h | sed -n 's/^Large-scale Atomic\/Molecular Massively Parallel Simulator - \(.*\)$/\1/p' | head -1)"
steps="$(awk '/^Loop time of/ {n += $9} END {print n}' "$work/log.lammps")"
cat > "$out/PROVENANCE.md" <<MD
# DEM sample: steady drainage of a silo (LAMMPS)

Made by \`${FUNNEL:+FUNNEL=1 }${HALF_ANGLE:+HALF_ANGLE=$HALF_ANGLE }bash tools/dem/run.sh\` on $(date -u +%Y-%m-%d) ($(uname -m), $(nproc) cores; one core used).

- Code: LAMMPS ${version:-unknown} (Debian package \`lammps\`), its GRANULAR package.
- Deck: \`tools/dem/silo.in\`; initial packing \`tools/dem/make_packing.py ${shape_args[*]}\`; sample
  \`tools/dem/subsample.py --every $keep --zcut $zcut --digits 3\`.
- Silo: ${walls}, ${floor_text}.
- Particles: ${flowing} flowing, diameters uniform in [0.9, 1.1] d, density 1 (mass pi/6 d^3 for
  d = 1), g = 1; lengths in d, time in tau = sqrt(d/g).
- Contacts: Hookean with tangential history (\`gran/hooke/history\`), kn = 2e4 in lj units
  (mass unit times g/d; 3.8e4 m_p g/d with m_p = pi/6 the mass of a d = 1 sphere), kt = 2/7 kn,
  normal damping 40 /tau, tangential damping half of it, friction 0.5 (particles and walls);
  restitution about 0.80 between particles; time step 4e-4 tau, the contact time over 28
  (0.0114 tau for two d = 1 spheres, 0.0097 tau for two of 0.9 d: over 24).
- Known shortcomings (the deck as run): the floor and plug particles are held by not being
  integrated, not by \`fix freeze\`, so LAMMPS takes the effective mass of a floor contact
  as half the particle's (restitution about 0.85 against the floor; 0.72 against the
  \`wall/gran\` side walls); and the refill keeps its fall speed, so it reaches the surface at
  about 7 sqrt(g d) and loosens the top few d of the packing (near 38 d). Both are far from
  the heights the comparison scores (profiles to 20 d, diffusion starting below 30 d).
- Run: settle ${settle} tau with the slot plugged, open, ${transient} tau to a steady flow, then
  ${dumped} tau dumped every ${every} tau${stopped_note}. Particles that fall below z = -3 d are lifted ${lift} d back
  on top ${lanes_text}, with their ids and velocities.
- Sample: every ${keep}th dumped snapshot (every $(python3 -c "print($keep*$every)") tau), particles above z = ${zcut} d left out
  (in free fall after a lift), 3 decimals; columns \`id radius x y z vx vy vz\`.
- Cost: ${wall:-unknown} wall (h:mm:ss, LAMMPS's own total) for the whole run, ${steps} time steps of ${flowing}
  flowing particles on one core of this machine, which other work shared.
MD
echo "sample and provenance in $out"
