#!/usr/bin/env python3
"""Initial LAMMPS data file for the quasi-2D silo drainage (tools/dem/silo.in).

Flowing particles (type 1) on a loose staggered lattice (centre spacing >= 1.1 d, so no two of
them overlap whatever their diameters in [0.9, 1.1] d), a rough floor of frozen particles
(type 2, d = 1, square lattice of spacing 1 d, top at z = 0) with a slot of width SLOT centred
on the silo, and a plug of frozen particles (type 3) closing the slot while the packing settles.
Lengths in the mean diameter d; the box is periodic in y (the thickness).
"""
import argparse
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
    a = ap.parse_args()
    rng = random.Random(a.seed)
    W, T = a.width, a.thickness
    atoms = []  # (type, diameter, x, y, z)
    # Floor and plug: centres at z = -0.5, so the floor's top is z = 0.
    centre = W / 2.0
    for i in range(int(round(W))):
        x = i + 0.5
        in_slot = abs(x - centre) < a.slot / 2.0
        for j in range(T):
            atoms.append((3 if in_slot else 2, 1.0, x, j + 0.5, -0.5))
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
            for j in range(ny):
                y = (j + 0.5 * b) * dy + dy / 2.0
                atoms.append((1, rng.uniform(0.9, 1.1), x0 + i * dx, y % T, z))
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
