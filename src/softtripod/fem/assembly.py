"""The simulated assembly of the kit: from the flat construction pose to the working pose, cached.

SOFA's tripod tutorial builds its scene in the construction pose (plate flat, servos at 60 mm,
arms up) and then moves the servos to "the initial position of the real robot"
(``setupanimation``): every servo body 35 mm towards the centre and every arm to SOFA's
``angleIn = -1.4965`` rad, both in proportion to one factor. :func:`assemble` does the same by
static continuation: the clamps move along that path in ``increments`` steps, each equilibrium
(under gravity) starting from the previous one. The result, the kit's rest pose (u = 0), does not
depend on the number of increments (10 and 60 agree to 1e-12 mm on the coarse mesh: in this pose
the legs are stretched, not buckled, so there is one equilibrium), and it is cached on disk beside
the meshes, keyed by everything it depends on, so it is solved once per mesh, geometry and
material.

Units: mm, kg, s, rad.
"""

from __future__ import annotations

import hashlib
import json
import os

import numpy as np

from ..errors import ConfigError, SimulationDiverged

__all__ = ["ASSEMBLY_INCREMENTS", "assemble", "assembled_pose"]

#: Continuation increments of the assembly path. More change nothing (see the module's notes);
#: fewer make some Newton solves of the fine mesh halve their load steps.
ASSEMBLY_INCREMENTS = 20

_FORMAT_VERSION = 1
#: Newton tolerance of the assembly's solves, mm: far below anything downstream resolves, so that
#: the cached pose is the same whatever path reached it.
_TOL_MM = 1e-10


def assemble(tripod, model=None, increments: int = ASSEMBLY_INCREMENTS) -> np.ndarray:
    """Node positions (N, 3), mm, of the assembled kit at rest (u = 0), solved now (no cache).

    Parameters
    ----------
    tripod : Tripod
        The robot (mesh, geometry, materials).
    model : FemModel, optional
        The FEM model to solve with (default ``tripod.build_model()``).
    increments : int
        Continuation steps along the assembly path (>= 1).

    Raises
    ------
    SimulationDiverged
        Newton found no equilibrium on the way.
    """
    from .integrators import static_equilibrium
    if not isinstance(increments, (int, np.integer)) or increments < 1:
        raise ConfigError(f"The 'increments' parameter of assemble must be an integer >= 1; "
                          f"got {increments!r}")
    # The assembly path moves the servo bodies too: it is solved without contact (at rest the
    # silicone touches nothing; a contact model re-equilibrates there, Tripod.static_pose).
    model = tripod.build_model(contact=False) if model is None else model
    x = tripod.rest_positions.copy()
    zero = np.zeros(3)
    for j in range(1, int(increments) + 1):
        s = j / increments
        fixed = tripod.fixed_positions(zero, assembly=s)
        if model.formulation != "standard":  # see Tripod._linear_predictor
            x = tripod._linear_predictor(model, x, fixed)
        try:
            x = static_equilibrium(model, tripod.fixed_nodes, fixed, x0=x, tol_mm=_TOL_MM)
        except SimulationDiverged as exc:
            raise SimulationDiverged(f"The assembly of the tripod failed at {s:.0%} of the way "
                                     f"to the working pose: {exc}") from exc
    return x


def _key(tripod) -> str:
    mesh = tripod.mesh
    digest = hashlib.sha256()
    for array in (mesh.nodes, mesh.tets, mesh.region):
        digest.update(np.ascontiguousarray(array).tobytes())
    payload = json.dumps({"mesh": digest.hexdigest(), "geometry": tripod.geometry.cache_key(),
                          "material": tripod.material_key(), "increments": ASSEMBLY_INCREMENTS,
                          "tol_mm": _TOL_MM, "format": _FORMAT_VERSION}, sort_keys=True)
    return hashlib.sha256(payload.encode()).hexdigest()[:20]


def assembled_pose(tripod, use_cache: bool = True) -> np.ndarray:
    """The kit's rest pose (u = 0) of ``tripod``: node positions (N, 3), mm, cached on disk.

    The cache lives in :func:`softtripod.fem.meshing.cache_dir`; a corrupt or mismatched entry is
    solved again. The returned array is a fresh copy.

    Parameters
    ----------
    tripod : Tripod
        The robot.
    use_cache : bool
        Read and write the on-disk cache.
    """
    from .meshing import cache_dir
    path = cache_dir() / f"tripod-pose-{tripod.level}-{_key(tripod)}.npz"
    if use_cache and path.exists():
        try:
            with np.load(path) as data:
                x = np.array(data["x"], dtype=float)
            if x.shape == tripod.rest_positions.shape and np.isfinite(x).all():
                return x
        except (OSError, KeyError, ValueError):
            pass  # solved again below
    x = assemble(tripod)
    if use_cache:
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_name(f"{path.stem}.{os.getpid()}.tmp.npz")
        np.savez(tmp, x=x)
        tmp.replace(path)
    return x.copy()

