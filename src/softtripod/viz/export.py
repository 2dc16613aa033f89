"""The deformed FEM mesh as a VTK unstructured grid (``.vtu``) for ParaView, written with meshio.

:func:`write_vtu` writes one pose of the tripod: the tetrahedra, the node positions (mm, robot
frame: y up, motor 1 on +x), the region tag of each element (cell data ``region``: 0 silicone,
1 printed top piece, 2-4 the clamps of arms 1-3, as :mod:`softtripod.fem.meshing`) and each node's
displacement from the construction pose (point data ``displacement_mm``, mm: the flat,
stress-free mesh, so that ParaView's "Warp By Vector" with factor -1 shows the plate as drawn).
:func:`read_vtu` reads such a file back.

Units: mm.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from .._validation import as_array
from ..errors import ConfigError, ShapeError

__all__ = ["VTU_SUFFIX", "write_vtu", "read_vtu"]

#: File suffix of the exported meshes.
VTU_SUFFIX = ".vtu"


def write_vtu(path, tripod, x) -> Path:
    """Write the tripod's mesh at node positions ``x`` to a ``.vtu`` file (meshio, XML, binary).

    Parameters
    ----------
    path : str or Path
        Output file; must end in ``.vtu``. Its folder is created; the file is written to a
        temporary name beside it and moved into place, so an interrupted write leaves no
        partial file.
    tripod : Tripod
        The FEM tripod whose mesh (tetrahedra, regions, construction-pose nodes) is written.
    x : array_like, shape (N, 3)
        Node positions, mm (e.g. :meth:`Tripod.static_pose` or a plant's ``snapshot()``).

    Returns
    -------
    Path
        The file written.

    Raises
    ------
    ConfigError
        ``path`` does not end in ``.vtu``.
    ShapeError
        ``x`` is not (N, 3) for the tripod's N nodes.
    NonFiniteError
        ``x`` holds NaN or inf.
    """
    import meshio

    path = Path(path)
    if path.suffix.lower() != VTU_SUFFIX:
        raise ConfigError(f"The 'path' parameter of write_vtu must end in {VTU_SUFFIX}; "
                          f"got {str(path)!r}")
    x = as_array(x, "x", "write_vtu", (tripod.n_nodes, 3))
    mesh = tripod.mesh
    grid = meshio.Mesh(
        points=np.array(x, dtype=np.float64),
        cells=[("tetra", np.asarray(mesh.tets, dtype=np.int64))],
        point_data={"displacement_mm": np.array(x - mesh.nodes, dtype=np.float64)},
        cell_data={"region": [np.asarray(mesh.region, dtype=np.int32)]},
    )
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    try:
        meshio.write(tmp, grid, file_format="vtu")
        tmp.replace(path)
    finally:
        if tmp.exists():
            tmp.unlink()
    return path


def read_vtu(path) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Read a file of :func:`write_vtu` back.

    Parameters
    ----------
    path : str or Path
        A ``.vtu`` file.

    Returns
    -------
    points : ndarray, shape (N, 3)
        Node positions, mm.
    tets : ndarray of int, shape (M, 4)
        Tetrahedra (node indices).
    region : ndarray of int, shape (M,)
        Region tag of each tetrahedron.
    displacement : ndarray, shape (N, 3)
        Displacement of each node from the construction pose, mm.

    Raises
    ------
    ShapeError
        The file holds no tetrahedra, or lacks the ``region`` or ``displacement_mm`` fields.
    """
    import meshio

    grid = meshio.read(Path(path))
    blocks = [k for k, block in enumerate(grid.cells) if block.type == "tetra"]
    if len(blocks) != 1 or "region" not in grid.cell_data or "displacement_mm" not in grid.point_data:
        raise ShapeError(f"{str(path)!r} is not a tripod mesh of write_vtu (one block of "
                         f"tetrahedra, cell data 'region', point data 'displacement_mm')")
    k = blocks[0]
    return (np.asarray(grid.points, float), np.asarray(grid.cells[k].data, int),
            np.asarray(grid.cell_data["region"][k], int),
            np.asarray(grid.point_data["displacement_mm"], float))
