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
    a = ap.parse_args()
    rng = random.Random(a.seed)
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


if __name__ == "__main__":
    main()
