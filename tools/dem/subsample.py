#!/usr/bin/env python3
"""The committed sample of a LAMMPS silo run (tools/dem/silo.in): every EVERY-th snapshot of
the dumped window, particles above ZCUT left out (they are in free fall after being lifted
back on top, not in the packing; siloflow sees them come back when they reappear below
ZCUT), coordinates and velocities rounded to DIGITS decimals, one gzipped file a snapshot
(dump.<timestep>.gz), columns `id radius x y z vx vy vz` with the box and its periodicity as
LAMMPS wrote them."""
import argparse
import glob
import gzip
import os
import re


def snapshots(path):
    """Yields (timestep, box lines, header columns, atom rows) of each snapshot in `path`."""
    with open(path) as f:
        lines = f.read().split("\n")
    i = 0
    while i < len(lines):
        if lines[i].startswith("ITEM: TIMESTEP"):
            step = int(lines[i + 1])
            n = int(lines[i + 3])
            box = lines[i + 4:i + 8]
            columns = lines[i + 8].split()[2:]
            rows = [lines[i + 9 + k].split() for k in range(n)]
            yield step, box, columns, rows
            i += 9 + n
        else:
            i += 1


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("dumps", help="folder of dump.<timestep>.txt files")
    ap.add_argument("out", help="folder for the sample")
    ap.add_argument("--every", type=int, default=2)
    ap.add_argument("--zcut", type=float, default=50.0)
    ap.add_argument("--digits", type=int, default=3)
    a = ap.parse_args()
    files = sorted(glob.glob(os.path.join(a.dumps, "dump.*.txt")),
                   key=lambda p: int(re.findall(r"\d+", os.path.basename(p))[0]))
    os.makedirs(a.out, exist_ok=True)
    keep = ["id", "radius", "x", "y", "z", "vx", "vy", "vz"]
    kept = 0
    for k, path in enumerate(files):
        if k % a.every:
            continue
        for step, box, columns, rows in snapshots(path):
            at = [columns.index(c) for c in keep]
            z = columns.index("z")
            rows = [r for r in rows if float(r[z]) <= a.zcut]
            text = [f"ITEM: TIMESTEP\n{step}\nITEM: NUMBER OF ATOMS\n{len(rows)}\n"]
            text.append("\n".join(box) + "\n")
            text.append("ITEM: ATOMS " + " ".join(keep) + "\n")
            fmt = f"%.{a.digits}f"
            for r in rows:
                values = [r[at[0]]] + [fmt % float(r[c]) for c in at[1:]]
                text.append(" ".join(values) + "\n")
            # mtime = 0: the same sample gives the same bytes whenever it is made.
            name = os.path.join(a.out, f"dump.{step}.gz")
            with gzip.GzipFile(name, "wb", compresslevel=9, mtime=0) as g:
                g.write("".join(text).encode())
            kept += 1
    print(f"{kept} snapshots of {len(files)} written to {a.out}")


if __name__ == "__main__":
    main()
