#!/usr/bin/env python3
"""Initial LAMMPS data file for the quasi-2D silo drainage (tools/dem/silo.in).

Flowing particles (type 1) on a loose staggered lattice (centre spacing >= 1.1 d, so no two of
them overlap whatever their diameters in [0.9, 1.1] d), a rough floor of frozen particles
(type 2, d = 1, square lattice of spacing 1 d, top at z = 0) with a slot of width SLOT centred
on the silo, and a plug of frozen particles (type 3) closing the slot while the packing settles.
Lengths in the mean diameter d; the box is periodic in y (the thickness).

With --half-angle, a wedge hopper (siloflow's `shape = "wedge"`): below --hopper-height the
side walls are inclined at that angle to the vertical, down to a floor that ends at the
slot's edges unless the hopper height leaves it wider; those walls are rough, frozen particles
(type 2, d = 1, 1 d apart along the incline and in y) whose surfaces lie on the wedge's walls
(centres 1/2 d outside them), and the flowing particles start at least 0.6 d inside them.
Without it the output is the box's, unchanged.

With --funnel, the pebble-bed reactor's funnel (siloflow's `shape = "funnel"`), 3D and walled
all round: a cylinder of radius --radius over a cone at --half-angle into an outlet tube of
radius --outlet-radius and length --outlet-length, open at its bottom (z = 0; the plug closes
it while the packing settles). Its walls are rings of frozen particles (type 2, d = 1, about
1 d apart along the wall and round it) whose surfaces lie on the walls; the axis is at
x = y = radius, and the flowing particles start on a loose cubic lattice (spacing 1.1 d) at
least 0.6 d inside the walls up to --fill-top.
"""
import argparse
import math
import random


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--width", type=float, default=40.0, help="silo width W (d)")
    ap.add_argument("--thickness", type=int, default=4, help="periodic thickness (d, integer)")
    ap.add_argument("--slot", type=int, default=6, help="slot width (d, integer)")
    ap.add_argument("--layers", type=int, default=67, help="lattice layers of flowing particles")
    ap.add_argument("--top", type=float, default=120.0, help="box top (d)")
    ap.add_argument("--seed", type=int, default=20261217)
    ap.add_argument("--out", default="silo.data")
    ap.add_argument("--half-angle", type=float, default=None,
                    help="wedge walls' angle to the vertical (degrees); a box without it")
    ap.add_argument("--hopper-height", type=float, default=None,
                    help="height (d) above which the wedge's walls are vertical; by default "
                         "the walls end at the slot's edges")
    ap.add_argument("--funnel", action="store_true",
                    help="the reactor's funnel (with --radius, --half-angle, --outlet-radius, "
                         "--outlet-length) instead of a quasi-2D silo")
    ap.add_argument("--radius", type=float, default=8.0, help="funnel: cylinder radius (d)")
    ap.add_argument("--outlet-radius", type=float, default=3.0, help="funnel: outlet radius (d)")
    ap.add_argument("--outlet-length", type=float, default=3.0, help="funnel: outlet tube (d)")
    ap.add_argument("--fill-top", type=float, default=48.0,
                    help="funnel: top of the loose lattice (d); it settles to about 2/3")
    a = ap.parse_args()
    rng = random.Random(a.seed)
    if a.funnel:
        return funnel(a, rng)
    W, T = a.width, a.thickness
    atoms = []  # (type, diameter, x, y, z)
    centre = W / 2.0
    # The wedge: half-width h(z) = floor + z tan up to the hopper height, W/2 above.
    if a.half_angle is not None:
        tan = math.tan(math.radians(a.half_angle))
        height = a.hopper_height if a.hopper_height is not None else (centre - a.slot / 2.0) / tan
        floor = centre - height * tan
        assert floor >= a.slot / 2.0 - 1e-9, "the walls meet the floor inside the slot"
    else:
        tan, height, floor = 0.0, 0.0, centre

    def half_width(z):
        return floor + min(max(z, 0.0), height) * tan

    # Floor and plug: centres at z = -0.5, so the floor's top is z = 0.
    for i in range(int(round(W))):
        x = i + 0.5
        if abs(x - centre) > floor:
            continue
        in_slot = abs(x - centre) < a.slot / 2.0
        for j in range(T):
            atoms.append((3 if in_slot else 2, 1.0, x, j + 0.5, -0.5))
    # The inclined walls: centres 1/2 d outside the wall lines, 1 d apart along them.
    if a.half_angle is not None:
        cos, sin = math.cos(math.radians(a.half_angle)), math.sin(math.radians(a.half_angle))
        length = height / cos
        for k in range(int(math.floor(length)) + 1):
            along = k + 0.5
            for side in (-1.0, 1.0):
                # Along the wall from its foot (floor, 0) up; outward normal (side cos, -sin).
                x = centre + side * (floor + along * sin + 0.5 * cos)
                z = along * cos - 0.5 * sin
                if 0.0 < x < W and z < height:
                    for j in range(T):
                        atoms.append((2, 1.0, x, j + 0.5, z))
    # Flowing particles: layers A (36 columns at W = 40) and B (35, offset by half a column and
    # half a row); rows 4/3 d apart in y (3 rows in a 4 d thickness), layers 0.7 d apart:
    # nearest centres 1.1 d apart, so diameters up to 1.1 d never overlap.
    dx, ny = 1.1, 3
    dy = T / ny
    for layer in range(a.layers):
        b = layer % 2
        z = 0.6 + 0.7 * layer
        x0 = 0.6 + 0.55 * b
        ncol = int((W - 0.6 - x0) / dx + 1e-9) + 1
        for i in range(ncol):
            x = x0 + i * dx
            if a.half_angle is not None and abs(x - centre) > half_width(z) - 0.6:
                continue
            for j in range(ny):
                y = (j + 0.5 * b) * dy + dy / 2.0
                atoms.append((1, rng.uniform(0.9, 1.1), x, y % T, z))
    with open(a.out, "w") as f:
        f.write("quasi-2D silo: flowing (1), floor (2), slot plug (3)\n\n")
        f.write(f"{len(atoms)} atoms\n3 atom types\n\n")
        f.write(f"0 {W} xlo xhi\n0 {T} ylo yhi\n-12 {a.top} zlo zhi\n\nAtoms # sphere\n\n")
        for k, (t, d, x, y, z) in enumerate(atoms, start=1):
            f.write(f"{k} {t} {d:.6f} 1.0 {x:.6f} {y:.6f} {z:.6f}\n")
    flowing = sum(1 for t in atoms if t[0] == 1)
    print(f"{a.out}: {len(atoms)} atoms, {flowing} flowing")


def ring(atoms, kind, radius, z, centre):
    """Frozen or plug particles round a circle of `radius` (d) at height z about the axis."""
    n = max(1, int(round(2.0 * math.pi * radius)))
    for k in range(n):
        phi = 2.0 * math.pi * k / n
        atoms.append((kind, 1.0, centre + radius * math.cos(phi), centre + radius * math.sin(phi), z))


def funnel(a, rng):
    """The funnel's data file: walls, plug and flowing particles (see the module docs)."""
    R, r0, tube = a.radius, a.outlet_radius, a.outlet_length
    tan = math.tan(math.radians(a.half_angle if a.half_angle is not None else 30.0))
    cone_top = tube + (R - r0) / tan
    c = R  # the axis is at x = y = R

    def wall_radius(z):
        return r0 if z <= tube else min(R, r0 + (z - tube) * tan)

    atoms = []
    # The plug: a disc of frozen particles (centres at z = -0.5) closing the tube's bottom.
    m = int(math.ceil(r0 + 0.5))
    for i in range(-m, m + 1):
        for j in range(-m, m + 1):
            if math.hypot(i, j) < r0 + 0.5:
                atoms.append((3, 1.0, c + i, c + j, -0.5))
    # The tube and the cylinder: rings 1 d apart, centres 1/2 d outside the wall.
    z = 0.5
    while z < tube:
        ring(atoms, 2, r0 + 0.5, z, c)
        z += 1.0
    z = cone_top + 0.5
    while z < a.top - 1.0:
        ring(atoms, 2, R + 0.5, z, c)
        z += 1.0
    # The cone: rings 1 d apart along its slant, centres 1/2 d outside it (outward normal
    # (cos, -sin) in the (r, z) plane).
    cos, sin = 1.0 / math.hypot(1.0, tan), tan / math.hypot(1.0, tan)
    length = (cone_top - tube) / cos
    for k in range(int(math.floor(length)) + 1):
        along = k + 0.5
        ring(atoms, 2, r0 + along * sin + 0.5 * cos, tube + along * cos - 0.5 * sin, c)
    # Flowing particles: a cubic lattice 1.1 d apart, 0.6 d inside the walls.
    h = 1.1
    n = int(R / h) + 1
    z = 0.6
    while z < a.fill_top:
        limit = wall_radius(z) - 0.6
        for i in range(-n, n + 1):
            for j in range(-n, n + 1):
                x, y = c + i * h + 0.55 * (int(round(z / 1.1)) % 2), c + j * h
                if math.hypot(x - c, y - c) <= limit:
                    atoms.append((1, rng.uniform(0.9, 1.1), x, y, z))
        z += h
    with open(a.out, "w") as f:
        f.write("funnel: flowing (1), walls (2), outlet plug (3)\n\n")
        f.write(f"{len(atoms)} atoms\n3 atom types\n\n")
        f.write(f"{-2.0} {2.0 * R + 2.0} xlo xhi\n{-2.0} {2.0 * R + 2.0} ylo yhi\n"
                f"-12 {a.top} zlo zhi\n\nAtoms # sphere\n\n")
        for k, (t, d, x, y, z) in enumerate(atoms, start=1):
            f.write(f"{k} {t} {d:.6f} 1.0 {x:.6f} {y:.6f} {z:.6f}\n")
    flowing = sum(1 for t in atoms if t[0] == 1)
    print(f"{a.out}: {len(atoms)} atoms, {flowing} flowing")


if __name__ == "__main__":
    main()
