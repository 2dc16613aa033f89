"""Linear tetrahedral meshes (node coordinates in mm) and a structured box mesher.

A :class:`TetMesh` is validated once, at construction: finite coordinates, indices in range,
every node used, and every element of non-zero volume. Elements given with a negative orientation
are re-ordered (two vertices swapped) so that every signed volume is positive, which the element
kernels rely on.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import numpy as np

from .._validation import as_array
from ..errors import ParameterError, ShapeError

__all__ = ["TetMesh", "box_mesh"]

# Faces of a positively oriented tetrahedron, each ordered so that its right-hand normal points out.
_OUTWARD_FACES = np.array([[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]], dtype=np.int64)


def _signed_volumes(nodes: np.ndarray, tets: np.ndarray) -> np.ndarray:
    x0 = nodes[tets[:, 0]]
    edges = nodes[tets[:, 1:]] - x0[:, None, :]
    return np.linalg.det(edges) / 6.0


@dataclass
class TetMesh:
    """A mesh of linear (4-node) tetrahedra.

    Parameters
    ----------
    nodes : array_like, shape (N, 3)
        Node coordinates, mm.
    tets : array_like of int, shape (M, 4)
        Node indices of each tetrahedron (0-based). Negatively oriented elements are re-ordered.

    Raises
    ------
    ShapeError
        Wrong shapes, indices out of range, unused nodes or degenerate (zero-volume) elements.
    NonFiniteError
        NaN or infinite coordinates.
    """

    nodes: np.ndarray
    tets: np.ndarray

    def __post_init__(self) -> None:
        owner = "TetMesh"
        nodes = as_array(self.nodes, "nodes", owner, (None, 3))
        raw = np.asarray(self.tets)
        if raw.ndim != 2 or raw.shape[1] != 4 or raw.shape[0] == 0:
            raise ShapeError(f"The 'tets' parameter of {owner} must have shape (M, 4) with M >= 1; "
                             f"got {raw.shape}")
        if not np.issubdtype(raw.dtype, np.integer):
            raise ShapeError(f"The 'tets' parameter of {owner} must hold integers; "
                             f"got dtype {raw.dtype}")
        tets = raw.astype(np.int64).copy()
        n = nodes.shape[0]
        if tets.min() < 0 or tets.max() >= n:
            raise ShapeError(f"The 'tets' parameter of {owner} must index nodes 0..{n - 1}; "
                             f"got indices {tets.min()}..{tets.max()}")
        if np.any(np.sort(tets, axis=1)[:, 1:] == np.sort(tets, axis=1)[:, :-1]):
            raise ShapeError(f"The 'tets' parameter of {owner} must have 4 distinct nodes per element")
        used = np.zeros(n, dtype=bool)
        used[tets.ravel()] = True
        if not used.all():
            unused = np.flatnonzero(~used)
            raise ShapeError(f"The 'nodes' parameter of {owner} must contain no unused node; "
                             f"got {unused.size} unused (first: {unused[0]})")
        vol = _signed_volumes(nodes, tets)
        scale = np.ptp(nodes, axis=0).max() ** 3 if n > 1 else 1.0
        tiny = 1e-12 * scale
        degenerate = np.abs(vol) <= tiny
        if degenerate.any():
            raise ShapeError(f"The 'tets' parameter of {owner} must describe elements of non-zero "
                             f"volume; got {int(degenerate.sum())} degenerate "
                             f"(first: element {int(np.flatnonzero(degenerate)[0])})")
        flip = vol < 0
        tets[flip, 2], tets[flip, 3] = tets[flip, 3].copy(), tets[flip, 2].copy()
        self.nodes = np.ascontiguousarray(nodes)
        self.tets = np.ascontiguousarray(tets)

    @property
    def n_nodes(self) -> int:
        """Number of nodes N."""
        return self.nodes.shape[0]

    @property
    def n_elements(self) -> int:
        """Number of tetrahedra M."""
        return self.tets.shape[0]

    def volumes(self, positions: np.ndarray | None = None) -> np.ndarray:
        """Element volumes, mm^3, shape (M,) (signed: negative means inverted).

        Parameters
        ----------
        positions : array_like, shape (N, 3), optional
            Deformed node positions, mm; default the reference ``nodes``.
        """
        x = self.nodes if positions is None else as_array(positions, "positions", "TetMesh.volumes",
                                                          (self.n_nodes, 3))
        return _signed_volumes(x, self.tets)

    def element_centroids(self) -> np.ndarray:
        """Element centroids in the reference configuration, mm, shape (M, 3)."""
        return self.nodes[self.tets].mean(axis=1)

    def boundary_faces(self) -> np.ndarray:
        """Triangles on the boundary, shape (F, 3), ordered so that their normals point outwards."""
        faces = self.tets[:, _OUTWARD_FACES].reshape(-1, 3)
        keys = np.sort(faces, axis=1)
        _, inverse, counts = np.unique(keys, axis=0, return_inverse=True, return_counts=True)
        return faces[counts[inverse.ravel()] == 1]

    def boundary_nodes(self) -> np.ndarray:
        """Sorted indices of the nodes on the boundary, shape (B,)."""
        return np.unique(self.boundary_faces())

    def nodes_in(self, predicate: Callable[[np.ndarray], np.ndarray]) -> np.ndarray:
        """Indices of the nodes whose reference position satisfies ``predicate``.

        Parameters
        ----------
        predicate : callable
            Takes the (N, 3) array of coordinates (mm) and returns a boolean array of shape (N,).

        Returns
        -------
        numpy.ndarray of int
            Sorted node indices.
        """
        mask = np.asarray(predicate(self.nodes))
        if mask.shape != (self.n_nodes,) or mask.dtype != bool:
            raise ShapeError(f"The 'predicate' parameter of TetMesh.nodes_in must return a boolean "
                             f"array of shape ({self.n_nodes},); got {mask.dtype} {mask.shape}")
        return np.flatnonzero(mask)


def box_mesh(size_mm: tuple[float, float, float] = (1.0, 1.0, 1.0),
             divisions: tuple[int, int, int] = (1, 1, 1),
             origin: tuple[float, float, float] = (0.0, 0.0, 0.0)) -> TetMesh:
    """A structured, conforming tetrahedral mesh of a box.

    Each of the ``nx * ny * nz`` hexahedral cells is split into six tetrahedra sharing the cell's
    main diagonal (Kuhn's decomposition), which keeps neighbouring cells conforming.

    Parameters
    ----------
    size_mm : tuple of 3 floats
        Edge lengths (lx, ly, lz), mm.
    divisions : tuple of 3 ints
        Cells along x, y and z (each >= 1).
    origin : tuple of 3 floats
        Position of the corner with the smallest coordinates, mm.

    Returns
    -------
    TetMesh
        ``(nx + 1) (ny + 1) (nz + 1)`` nodes (node ``(i, j, k)`` has index
        ``(i * (ny + 1) + j) * (nz + 1) + k``) and ``6 nx ny nz`` tetrahedra.
    """
    size = as_array(size_mm, "size_mm", "box_mesh", (3,))
    if np.any(size <= 0):
        raise ParameterError(f"The 'size_mm' parameter of box_mesh must be > 0; got {tuple(size)}")
    org = as_array(origin, "origin", "box_mesh", (3,))
    div = np.asarray(divisions)
    if div.shape != (3,) or not np.issubdtype(div.dtype, np.integer) or np.any(div < 1):
        raise ParameterError(f"The 'divisions' parameter of box_mesh must be 3 integers >= 1; "
                             f"got {divisions!r}")
    nx, ny, nz = (int(d) for d in div)
    axes = [np.linspace(0.0, size[a], int(div[a]) + 1) + org[a] for a in range(3)]
    gx, gy, gz = np.meshgrid(*axes, indexing="ij")
    nodes = np.column_stack([gx.ravel(), gy.ravel(), gz.ravel()])

    def index(i, j, k):
        return (i * (ny + 1) + j) * (nz + 1) + k

    i, j, k = np.meshgrid(np.arange(nx), np.arange(ny), np.arange(nz), indexing="ij")
    i, j, k = i.ravel(), j.ravel(), k.ravel()
    unit = np.eye(3, dtype=np.int64)
    tets = []
    for perm in ([0, 1, 2], [0, 2, 1], [1, 0, 2], [1, 2, 0], [2, 0, 1], [2, 1, 0]):
        step1 = unit[perm[0]]
        step2 = step1 + unit[perm[1]]
        corners = [np.zeros(3, dtype=np.int64), step1, step2, np.ones(3, dtype=np.int64)]
        tets.append(np.column_stack([index(i + c[0], j + c[1], k + c[2]) for c in corners]))
    return TetMesh(nodes=nodes, tets=np.vstack(tets))
