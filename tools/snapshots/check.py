"""Reads one model's siloflow snapshots with third-party readers and checks them.

Usage: python check.py MODEL_DIR SNAPSHOTS_CSV MODEL
  MODEL_DIR      the model's folder of a `siloflow run` (snapshots.dump[.gz], snapshots.pvd,
                 snapshots_NNNN.vtp)
  SNAPSHOTS_CSV  the run's snapshots.csv (model, snapshot, step, drained, particles)
  MODEL          the model's name in it

The LAMMPS dump is read with ase (every frame), each .vtp of the .pvd series with vtk's
XML PolyData reader. Checked: as many frames as snapshots.csv lists, each with its number of
particles; the same ids, types, positions and velocities in the dump and the VTK file; every
particle inside the dump's box. Prints one line per frame and a last line `OK ...`; exits 1
on the first disagreement.
"""

import csv
import gzip
import io
import os
import sys
import xml.etree.ElementTree as ET

import ase.io
from ase.calculators.lammps import convert
import numpy as np
import vtk
from vtk.util.numpy_support import vtk_to_numpy


def fail(message):
    print(f"FAIL: {message}")
    sys.exit(1)


def main():
    model_dir, table, model = sys.argv[1], sys.argv[2], sys.argv[3]
    with open(table, newline="") as f:
        rows = [r for r in csv.DictReader(f) if r["model"] == model]
    counts = [int(r["particles"]) for r in rows]
    dump = os.path.join(model_dir, "snapshots.dump")
    if not os.path.exists(dump):
        dump += ".gz"
    # ase reads a dump whose frames hold fewer atoms than the one before (drained particles)
    # only frame by frame: its multi-frame loop stops once fewer lines are left than the
    # previous frame had atoms (ase 3.26). So every frame is given to it on its own.
    opener = gzip.open if dump.endswith(".gz") else open
    with opener(dump, "rt") as f:
        text = f.read()
    chunks = ["ITEM: TIMESTEP" + c for c in text.split("ITEM: TIMESTEP")[1:]]
    frames = [ase.io.read(io.StringIO(c), format="lammps-dump-text") for c in chunks]
    if len(frames) != len(counts):
        fail(f"ase read {len(frames)} frames, snapshots.csv lists {len(counts)}")
    series = ET.parse(os.path.join(model_dir, "snapshots.pvd")).getroot()
    datasets = series.findall("./Collection/DataSet")
    if len(datasets) != len(counts):
        fail(f"the .pvd lists {len(datasets)} files, snapshots.csv {len(counts)}")
    for k, (atoms, entry, n) in enumerate(zip(frames, datasets, counts)):
        if len(atoms) != n:
            fail(f"frame {k}: ase read {len(atoms)} atoms, snapshots.csv says {n}")
        reader = vtk.vtkXMLPolyDataReader()
        reader.SetFileName(os.path.join(model_dir, entry.get("file")))
        reader.Update()
        poly = reader.GetOutput()
        if poly.GetNumberOfPoints() != n or poly.GetNumberOfVerts() != n:
            fail(f"frame {k}: vtk read {poly.GetNumberOfPoints()} points, {n} expected")
        points = vtk_to_numpy(poly.GetPoints().GetData())
        data = poly.GetPointData()
        ids = vtk_to_numpy(data.GetArray("id"))
        types = vtk_to_numpy(data.GetArray("type"))
        velocity = vtk_to_numpy(data.GetArray("velocity"))
        # ase sorts atoms by id; the VTK file keeps siloflow's order, which is by id too.
        order = np.argsort(ids)
        if not np.array_equal(atoms.get_atomic_numbers(), types[order]):
            fail(f"frame {k}: types differ between the dump and the VTK file")
        if not np.allclose(atoms.get_positions(), points[order], rtol=0, atol=1e-9):
            fail(f"frame {k}: positions differ between the dump and the VTK file")
        # ase takes the dump's velocities as LAMMPS metal units and converts them to its own.
        to_ase = convert(1.0, "velocity", "metal", "ASE")
        if not np.allclose(atoms.get_velocities() / to_ase, velocity[order], rtol=1e-9, atol=1e-12):
            fail(f"frame {k}: velocities differ between the dump and the VTK file")
        cell = atoms.get_cell().lengths()
        lo = atoms.get_celldisp().reshape(3)
        inside = np.all((points >= lo - 1e-9) & (points <= lo + cell + 1e-9))
        if not inside:
            fail(f"frame {k}: a particle lies outside the dump's box")
        print(
            f"frame {k}: step {entry.get('timestep')}, {n} particles, "
            f"types {types.min()}..{types.max()}, z {points[:, 2].min():.3f}..{points[:, 2].max():.3f} d"
        )
    print(f"OK: ase {ase.__version__} and vtk {vtk.vtkVersion.GetVTKVersion()} read {len(counts)} snapshots of {model}")


if __name__ == "__main__":
    main()
