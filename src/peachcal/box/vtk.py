"""A box run as a VTK time series, for ParaView: the fruits and the walls at the
settled start and at every snapshot (box.result.BodyFrame), written into the run
folder's ``vtk/`` (docs/formats.md).

- ``fruits.pvd``: the collection of ``fruits_NNNN.vtu``, one per frame (its
  ``timestep``: the time [s] from the start of the vibration, 0 the settled start),
  each one vertex per fruit at its centre with the point data ``radius_m``,
  ``velocity_m_s`` (3 components), ``deformation_mm`` (at its bottom contact: PCT1 on
  the box bottom, PCT3 on the fruit below, as deformations.csv has them),
  ``deformation_max_mm`` (the largest at its contact points), ``dissipated_J`` (its
  share of its contacts' dissipation since the vibration started: damage.csv's
  ``dissipated_J`` at that time), ``fruit_id`` and ``layer``. In ParaView, a Glyph
  filter (Sphere, Scale Array ``radius_m``, Scale Factor 2: the sphere glyph's radius
  is 0.5) draws the fruits.
- ``walls.pvd``: the collection of ``walls_NNNN.vtu``, one quad per wall (the bottom
  and the four sides, where the table has moved them then: box.frames.wall_quads) with
  the cell data ``wall_id`` (0 bottom, 1-4 side x0, x1, y0, y1: box.damage.WALL_NAMES).

The files are written with meshio (VTK's XML unstructured grid, zlib-compressed
binary), chosen over pyevtk because it writes a file under the name and format it is
given, so that each one goes through files.atomic_path (a temporary file in the
folder, moved into place with the umask's permissions) like every other file of the
run folder, where pyevtk appends its own extension to the name and opens the files
itself; and because it reads the files back (the tests do). The ``.pvd`` collection,
a short XML index of the files, is written here.
"""

import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np

from peachcal.files import atomic_path, write_atomic

__all__ = ["FRUIT_FIELDS", "write_vtk"]

#: the point data of a fruits_NNNN.vtu and their meaning
FRUIT_FIELDS = {"radius_m": "radius [m]", "velocity_m_s": "velocity [m/s], 3 components",
                "deformation_mm": "deformation at the bottom contact (PCT1 or PCT3) [mm]",
                "deformation_max_mm": "largest deformation at the contact points [mm]",
                "dissipated_J": "energy dissipated since the vibration started [J]",
                "fruit_id": "fruit number (deformations.csv's fruit_id)",
                "layer": "layer, 1 the bottom"}


def _write_mesh(path, mesh):
    import meshio

    with atomic_path(path) as tmp:
        meshio.write(tmp, mesh, file_format="vtu")


def _collection(entries):
    """A .pvd file's text: the data sets ``entries`` [(time [s], file name)]."""
    root = ET.Element("VTKFile", type="Collection", version="0.1", byte_order="LittleEndian")
    collection = ET.SubElement(root, "Collection")
    for time, name in entries:
        ET.SubElement(collection, "DataSet", timestep=format(time, ".17g"), group="",
                      part="0", file=name)
    ET.indent(root)
    return '<?xml version="1.0"?>\n' + ET.tostring(root, encoding="unicode") + "\n"


def write_vtk(result, folder):
    """Write the VTK time series of a box run into ``folder`` (module docstring).

    Parameters
    ----------
    result : BoxResult
        A run that kept its frames (box.run.simulate with ``frames``; simulate-box
        ``--vtk``).
    folder : path
        The folder to write, made if missing (a run folder's ``vtk/``).

    Returns
    -------
    list of Path
        The two collections, ``fruits.pvd`` and ``walls.pvd``.
    """
    import meshio

    if not result.frames:
        raise ValueError("the result holds no frames of the bodies: run it with `frames` "
                         "(box.run.simulate) to write its VTK series")
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    fruits = result.fruits
    radius = fruits["diameter_m"].to_numpy(float) / 2
    n = len(radius)
    vertices = [("vertex", np.arange(n).reshape(n, 1))]
    entries = {"fruits": [], "walls": []}
    for k, frame in enumerate(result.frames):
        name = f"fruits_{k:04d}.vtu"
        _write_mesh(folder / name, meshio.Mesh(frame.position, vertices, point_data={
            "radius_m": radius, "velocity_m_s": frame.velocity,
            "deformation_mm": frame.deformation, "deformation_max_mm": frame.deformation_max,
            "dissipated_J": frame.dissipated, "fruit_id": np.arange(1, n + 1),
            "layer": fruits["layer"].to_numpy(np.int64)}))
        entries["fruits"].append((frame.time, name))
        walls = len(frame.walls)
        name = f"walls_{k:04d}.vtu"
        _write_mesh(folder / name, meshio.Mesh(
            frame.walls.reshape(-1, 3), [("quad", np.arange(4 * walls).reshape(walls, 4))],
            cell_data={"wall_id": [np.arange(walls)]}))
        entries["walls"].append((frame.time, name))
    written = []
    for what, items in entries.items():
        path = folder / f"{what}.pvd"
        write_atomic(path, _collection(items))
        written.append(path)
    return written
