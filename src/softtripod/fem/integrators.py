"""Implicit time integration of the FEM model, and its static equilibrium.

Both schemes solve, at every step, the nonlinear equation of motion at the end of the step,

.. math:: M a_{n+1} + D(x_{n+1}) v_{n+1} + f_{int}(x_{n+1}) = f_{ext} + f_g,

(the paper's (1)/(11) with H^T u + H_F F_d the external and prescribed loads) for the position
increment dx = x_{n+1} - x_n of the free nodes, the fixed nodes (Dirichlet) taking their prescribed
positions. With c_k, c_v below, the residual is

.. math:: r(dx) = M (dx - p_n) + c_k (f_{int}(x_n + dx) + D v_{n+1}(dx) - f_{ext} - f_g)

- :class:`ImplicitEuler`: v_{n+1} = dx / dt, p_n = dt v_n, c_k = dt^2 (first order, dissipative);
- :class:`Newmark` (average acceleration, beta = 1/4, gamma = 1/2, i.e. the trapezoidal rule):
  v_{n+1} = 2 dx / dt - v_n, p_n = dt v_n + dt^2 a_n / 4, c_k = dt^2 / 4 (second order,
  energy-conserving for undamped linear dynamics).

The damping D v_{n+1} = alpha M v_{n+1} + beta K_w v_{n+1} uses the element rotations of the start
of the step (as SOFA), so it is linear in v_{n+1} and always dissipative.

Newton's method (Deuflhard's damped form with the monotonicity test) solves r(dx) = 0 with the
matrix J = (1 + c_k alpha dv) M + c_k K_p(x_f) + c_k beta dv K_w(x_n), dv = d v_{n+1} / d dx,
K_p the positive semi-definite projection of the co-rotational tangent (see FemModel),
factorised once (banded Cholesky after reverse Cuthill-McKee ordering, or SuperLU) at some
configuration x_f and reused across iterations and steps
(modified Newton). Reuse is sound because the residual is exact: any nearby J converges to the
same implicit solution, only the contraction rate changes. The co-rotational stiffness turns
with the body, so a factorisation from x_f is reused as Q J(x_f) Q^T, Q the per-node rotations
since x_f (``rotate_factorization``): large rotations of the arms then cost no refactorisation.
J is rebuilt only when the time step changes, when a trial step fails the monotonicity test, or
when the iterations left at the observed contraction rate would cost more than a factorisation
(a factorisation counted as ``refactor_cost_ratio`` iterations: a fixed ratio, not timings, so that
a run gives the same numbers whatever the machine's load). ``full_newton=True`` refactorises at
every iteration instead.
"""

from __future__ import annotations

import abc
import time
from dataclasses import dataclass

import numpy as np
import scipy.sparse.linalg as spla

from .._validation import as_array, check_positive
from ..errors import (NotResetError, ParameterError, ParameterTypeError, ShapeError,
                      SimulationDiverged)
from . import kernels
from .linsolve import BandedCholesky, NotPositiveDefinite, SparseLU
from .materials import LAW_COROTATIONAL
from .model import FemModel

__all__ = ["ImplicitEuler", "Newmark", "IntegratorStats", "static_equilibrium", "free_dofs"]


def free_dofs(n_nodes: int, fixed_nodes) -> np.ndarray:
    """Indices (node-major, 3 per node) of the DOFs of the nodes not in ``fixed_nodes``.

    Parameters
    ----------
    n_nodes : int
        Number of mesh nodes N.
    fixed_nodes : array_like of int
        Dirichlet nodes.

    Returns
    -------
    numpy.ndarray of int
        Sorted DOF indices 3 i + (0, 1, 2) of the free nodes i.
    """
    fixed = _check_fixed(fixed_nodes, n_nodes, "free_dofs")
    mask = np.ones(n_nodes, dtype=bool)
    mask[fixed] = False
    nodes = np.flatnonzero(mask)
    return (3 * nodes[:, None] + np.arange(3)).ravel()


def _check_fixed(fixed_nodes, n_nodes: int, owner: str) -> np.ndarray:
    arr = np.asarray([] if fixed_nodes is None else fixed_nodes)
    if arr.size == 0:
        arr = np.zeros(0, dtype=np.int64)
    if arr.ndim != 1 or not np.issubdtype(arr.dtype, np.integer):
        raise ShapeError(f"The 'fixed_nodes' parameter of {owner} must be a 1-D integer array; "
                         f"got {fixed_nodes!r}")
    arr = arr.astype(np.int64)
    if arr.size and (arr.min() < 0 or arr.max() >= n_nodes):
        raise ShapeError(f"The 'fixed_nodes' parameter of {owner} must lie in 0..{n_nodes - 1}; "
                         f"got {arr.min()}..{arr.max()}")
    if np.unique(arr).size != arr.size:
        raise ShapeError(f"The 'fixed_nodes' parameter of {owner} must not repeat a node")
    return arr


@dataclass
class IntegratorStats:
    """Counters of an integrator: last step's Newton figures and cumulative times (s).

    Attributes
    ----------
    iterations : int
        Newton iterations of the last step (0 when its first increment passed the stop test).
    residual_mm : float
        Size of the last Newton increment of the last step, mm.
    steps, newton_iterations, factorizations : int
        Totals since ``reset()``.
    force_s, assembly_s, factor_s, solve_s, other_s : float
        Cumulative wall time in force kernels, Newton-matrix assembly, factorisation, solves
        (with the rotation of the factors) and the rest of ``step()``, s.
    """

    iterations: int = 0
    residual_mm: float = 0.0
    steps: int = 0
    newton_iterations: int = 0
    factorizations: int = 0
    force_s: float = 0.0
    assembly_s: float = 0.0
    factor_s: float = 0.0
    solve_s: float = 0.0
    other_s: float = 0.0

    def total_s(self) -> float:
        """Total time spent in ``step()``, s."""
        return self.force_s + self.assembly_s + self.factor_s + self.solve_s + self.other_s


class _ImplicitScheme(abc.ABC):
    """Shared machinery of the implicit integrators (see the module docstring)."""

    _name = "integrator"

    def __init__(self, model: FemModel, fixed_nodes=(), newton_tol_mm: float = 1e-4,
                 max_iterations: int = 40, refactor_after: int = 12,
                 full_newton: bool = False, newton_matrix: str = "projected",
                 rotate_factorization: bool = True, linear_solver: str = "auto",
                 refactor_cost_ratio: float = 4.0) -> None:
        owner = type(self).__name__
        if not isinstance(model, FemModel):
            raise ParameterTypeError(f"The 'model' parameter of {owner} must be a FemModel; "
                                     f"got {type(model).__name__}")
        self.model = model
        self.fixed_nodes = _check_fixed(fixed_nodes, model.n_nodes, owner)
        self.newton_tol_mm = check_positive(newton_tol_mm, "newton_tol_mm", owner)
        for name, value in (("max_iterations", max_iterations), ("refactor_after", refactor_after)):
            if not isinstance(value, (int, np.integer)) or value < 1:
                raise ParameterError(f"The '{name}' parameter of {owner} must be an integer >= 1; "
                                     f"got {value!r}")
        self.max_iterations = int(max_iterations)
        self.refactor_after = int(refactor_after)
        self.refactor_cost_ratio = check_positive(refactor_cost_ratio, "refactor_cost_ratio", owner)
        self.full_newton = bool(full_newton)
        if newton_matrix not in ("projected", "exact", "warped"):
            raise ParameterError(f"The 'newton_matrix' parameter of {owner} must be 'projected', "
                                 f"'exact' or 'warped'; got {newton_matrix!r}")
        self.newton_matrix = newton_matrix
        self.rotate_factorization = bool(rotate_factorization)
        if linear_solver not in ("auto", "banded", "superlu"):
            raise ParameterError(f"The 'linear_solver' parameter of {owner} must be 'auto', "
                                 f"'banded' or 'superlu'; got {linear_solver!r}")
        if linear_solver == "auto":
            linear_solver = "superlu" if newton_matrix == "exact" else "banded"
        self.linear_solver = linear_solver
        self._banded = None
        self._free = free_dofs(model.n_nodes, self.fixed_nodes)
        self._free_nodes = self._free[::3] // 3
        self._rot_fact = None
        self._node_rot = None
        self._rot_now = np.empty((model.mesh.n_elements, 3, 3))
        self.x: np.ndarray | None = None
        self.v: np.ndarray | None = None
        self.a: np.ndarray | None = None
        self.time = 0.0
        self.stats = IntegratorStats()
        self._lu = None
        self._lu_dt = None
        self._theta = None
        self._rot = None
        self._timers = [0.0, 0.0, 0.0]

    # --- scheme-specific kinematics -------------------------------------------------
    @abc.abstractmethod
    def _coefficients(self, dt: float) -> tuple[float, float]:
        """(c_k, dv) with dv = d v_{n+1} / d dx."""

    @abc.abstractmethod
    def _predictor(self, dt: float) -> np.ndarray:
        """Starting guess for dx (mm) from the state at the start of the step."""

    @abc.abstractmethod
    def _inertia_offset(self, dt: float) -> np.ndarray:
        """p_n such that the inertia term of the scaled residual is M (dx - p_n)."""

    @abc.abstractmethod
    def _velocity(self, dx: np.ndarray, dt: float) -> np.ndarray:
        """v_{n+1} (mm/s) for the increment dx."""

    @abc.abstractmethod
    def _acceleration(self, dx: np.ndarray, v_new: np.ndarray, dt: float) -> np.ndarray:
        """a_{n+1} (mm/s^2) for the increment dx and the new velocity."""

    # --- public interface -----------------------------------------------------------
    def reset(self, x0, v0=None, external_force=None) -> None:
        """Set the state: positions x0 (N, 3) mm and velocities v0 (N, 3) mm/s (default 0).

        ``external_force`` (N, 3) mN, used only by second-order schemes to start from the
        consistent initial acceleration. The factorisation is dropped.
        """
        owner = f"{type(self).__name__}.reset"
        n = self.model.n_nodes
        x0 = np.array(as_array(x0, "x0", owner, (n, 3)))
        v0 = np.zeros((n, 3)) if v0 is None else np.array(as_array(v0, "v0", owner, (n, 3)))
        f_ext = None if external_force is None else as_array(external_force, "external_force",
                                                             owner, (n, 3))
        self.x, self.v = x0, v0
        self.a = self._initial_acceleration(f_ext)
        self.time = 0.0
        self.stats = IntegratorStats()
        self._lu = None
        self._lu_dt = None
        self._theta = None

    def _initial_acceleration(self, f_ext) -> np.ndarray:
        return np.zeros_like(self.x)

    def _factorized(self, pat, data: np.ndarray, pivot: bool):
        """A factorisation of the Newton matrix: banded Cholesky if SPD, else SuperLU.

        Returns None when the banded Cholesky fails and ``pivot`` is False (the caller then
        builds a positive definite matrix instead).
        """
        if self._banded is None and self.linear_solver == "banded":
            self._banded = BandedCholesky(pat.indptr, pat.indices)
        if self._banded is not None:
            try:
                self._banded.factorize(data)
                return self._banded
            except NotPositiveDefinite:
                if not pivot:
                    return None
        lu = SparseLU(pat.indptr, pat.indices, 0.1 if pivot else 0.0)
        try:
            lu.factorize(data)
        except RuntimeError as exc:
            raise SimulationDiverged(f"{self._name}: the Newton matrix is singular ({exc})") from exc
        return lu

    def _newton_data(self, x: np.ndarray, dt: float, kind: str):
        """CSR data of J at x for a stiffness kind; its damping part at the start of the step."""
        model = self.model
        c_k, dv = self._coefficients(dt)
        damping = c_k * dv * model.rayleigh_stiffness
        mass = 1.0 + c_k * dv * model.rayleigh_mass
        exact = c_k if kind == "exact" else 0.0
        warped = c_k if kind == "warped" else 0.0
        projected = c_k if kind == "projected" else 0.0
        if x is self.x:
            return model._combined_data(x, self._free, mass, exact, warped + damping, projected,
                                        volumetric_coef=c_k, friction=True)
        pat, data, inverted = model._combined_data(x, self._free, mass, exact, warped, projected,
                                                   volumetric_coef=c_k, friction=True)
        if damping:
            _, extra, more = model._combined_data(self.x, self._free, 0.0, 0.0, damping)
            data += extra
            inverted += more
        return pat, data, inverted

    def _factorize(self, x: np.ndarray, dt: float) -> None:
        """Factorise J at x.

        With ``newton_matrix="projected"`` and the Neo-Hookean law, J first takes the law's own
        tangent, and the co-rotational projection only where that one is not positive definite:
        at the tripod's strains the co-rotational matrix is too far from the Neo-Hookean
        Jacobian for Newton to contract.
        """
        model = self.model
        kind = self.newton_matrix
        first = "exact" if kind == "projected" and model._law != LAW_COROTATIONAL else kind
        t0 = time.perf_counter()
        pat, data, inverted = self._newton_data(x, dt, first)
        t1 = time.perf_counter()
        self.stats.assembly_s += t1 - t0
        if inverted:
            raise SimulationDiverged(f"{self._name}: {inverted} inverted element(s) while "
                                     f"building the Newton matrix")
        self._lu = self._factorized(pat, data, pivot=first == "exact" and kind == "exact")
        if self._lu is None:
            t2 = time.perf_counter()
            pat, data, _ = self._newton_data(x, dt, "projected")
            t1 = time.perf_counter()
            self.stats.assembly_s += t1 - t2
            self._lu = self._factorized(pat, data, pivot=True)
        self._lu_dt = dt
        if self.rotate_factorization:
            self._rot_fact, _ = model._rotations(x)
        self._node_rot = None
        self.stats.factor_s += time.perf_counter() - t1
        self.stats.factorizations += 1

    def step(self, dt: float, fixed_positions=None, external_force=None) -> None:
        """Advance by ``dt`` seconds; the new state is in ``x`` (mm) and ``v`` (mm/s).

        Parameters
        ----------
        dt : float
            Time step, s (> 0).
        fixed_positions : array_like, shape (k, 3), optional
            Positions (mm) of ``fixed_nodes`` at the end of the step; default: unchanged.
        external_force : array_like, shape (N, 3), optional
            External nodal forces at the end of the step, mN (gravity is added by the model).

        Raises
        ------
        NotResetError
            ``reset()`` was not called.
        SimulationDiverged
            Non-finite state, inverted elements or Newton not converged in ``max_iterations``.
            The state is left at the start of the step.
        """
        if self.x is None:
            raise NotResetError(f"{type(self).__name__}.step() called before reset()")
        t_start = time.perf_counter()
        owner = f"{type(self).__name__}.step"
        dt = check_positive(dt, "dt", owner)
        model = self.model
        fixed = self.fixed_nodes
        if fixed_positions is None:
            target = self.x[fixed]
        else:
            target = as_array(fixed_positions, "fixed_positions", owner, (fixed.size, 3))
        load = model.gravity_force()
        if external_force is not None:
            load = load + as_array(external_force, "external_force", owner, (model.n_nodes, 3))
        self._timers = [0.0, 0.0, 0.0]  # force, assembly + factorisation, solve
        self._node_rot = None
        t0 = time.perf_counter()
        self._rot = None
        if model.rayleigh_stiffness:
            # Damping uses the element rotations at the start of the step (as SOFA): D v_{n+1}
            # is then linear in v_{n+1} and its derivative is exact in the Newton matrix.
            self._rot, inverted = model._rotations(self.x)
            if inverted:
                raise SimulationDiverged(f"{self._name}: {inverted} inverted element(s) at "
                                         f"t = {self.time:.6g} s")
        self._timers[0] += time.perf_counter() - t0
        contact = model.contact
        if contact is not None:
            contact.begin_step(self.x, dt)
        try:
            if self._lu is None or self._lu_dt != dt or self.full_newton:
                self._timed_factorize(self.x, dt)
            dx, iterations, increment = self._newton(dt, target, load)
        finally:
            if contact is not None:
                contact.end_step()
        v_new = self._velocity(dx, dt)
        a_new = self._acceleration(dx, v_new, dt)
        if not (np.isfinite(dx).all() and np.isfinite(v_new).all()):
            raise SimulationDiverged(f"{self._name}: non-finite state at t = {self.time + dt:.6g} s")
        self.x = self.x + dx
        self.v = v_new
        self.a = a_new
        self.time += dt
        stats = self.stats
        force_s, factor_s, solve_s = self._timers
        stats.iterations = iterations
        stats.residual_mm = increment
        stats.steps += 1
        stats.newton_iterations += iterations
        stats.force_s += force_s
        stats.solve_s += solve_s
        # assembly and factorisation times are added by _factorize; 'other' is the remainder.
        stats.other_s += max(time.perf_counter() - t_start - force_s - factor_s - solve_s, 0.0)

    def _timed_factorize(self, x: np.ndarray, dt: float) -> None:
        t0 = time.perf_counter()
        self._factorize(x, dt)
        self._timers[1] += time.perf_counter() - t0

    def _increment(self, dx: np.ndarray, p: np.ndarray, load: np.ndarray, dt: float):
        """Newton increment -J^{-1} r(dx) on the free DOFs, or None if dx inverts an element."""
        model = self.model
        c_k, _ = self._coefficients(dt)
        v_new = self._velocity(dx, dt)
        forces = np.zeros_like(dx)
        t0 = time.perf_counter()
        rotate = self.rotate_factorization
        # Node rotations are refreshed at the first increment after each factorisation and
        # once per step: within a step they change by far less than the iteration tolerates.
        refresh = rotate and self._node_rot is None
        _, inverted = model._forces(self.x + dx, v_new, model.rayleigh_stiffness, forces,
                                    self._rot, self._rot_now if refresh else None, True)
        t1 = time.perf_counter()
        self._timers[0] += t1 - t0
        if inverted:
            return None
        if model.lumped_mass:
            rhs = np.empty((self._free_nodes.size, 3))
            kernels.lumped_newton_rhs(dx, p, forces, v_new, load, model.nodal_masses(), c_k,
                                      model.rayleigh_mass, self._free_nodes, rhs)
        else:
            r = model.mass_times(dx - p) + c_k * (
                forces + model.rayleigh_mass * model.mass_times(v_new) - load)
            rhs = -r.reshape(-1, 3)[self._free_nodes]
        if rotate:
            # J(x) ~ Q J(x_f) Q^T with Q the node rotations since the factorisation x_f: the
            # co-rotational stiffness turns with the body, so the old factors stay usable.
            if refresh:
                self._node_rot = np.ascontiguousarray(
                    model._node_rotations(self._rot_now, self._rot_fact)[self._free_nodes])
            q = self._node_rot
            local = np.empty_like(rhs)
            kernels.rotate_nodes(q, rhs, True, local)
            solved = self._lu.solve(local.reshape(-1)).reshape(-1, 3)
            delta = np.empty_like(solved)
            kernels.rotate_nodes(q, solved, False, delta)
            delta = delta.reshape(-1)
        else:
            delta = self._lu.solve(rhs.reshape(-1))
        self._timers[2] += time.perf_counter() - t1
        if not np.isfinite(delta).all():
            return None
        return delta

    def _converged(self, norm: float, theta: float | None) -> bool:
        """Stop test on the pending increment, with Hairer and Wanner's error estimate.

        With the contraction rate theta of the iteration, the error left after applying an
        increment of size |delta| is about theta / (1 - theta) |delta|; the iteration stops when
        that (or |delta| itself) is below the tolerance (Hairer and Wanner, Solving ODEs II,
        section IV.8). theta starts from the previous step's.
        """
        if norm <= self.newton_tol_mm:
            return True
        return theta is not None and theta < 0.9 and theta / (1.0 - theta) * norm <= self.newton_tol_mm

    def _refactor_pays(self, rate: float, norm: float) -> bool:
        """True when the iterations left at this contraction rate cost more than a new matrix.

        A factorisation costs ``refactor_cost_ratio`` iterations (a fixed ratio: decisions that
        depended on wall-clock timings made results vary with the machine's load, by ~5e-3 mm);
        after a refactorisation about three more iterations are counted.
        """
        if rate >= 0.9:
            return True
        remaining = np.log(self.newton_tol_mm / norm) / np.log(max(rate, 1e-12))
        return remaining > self.refactor_cost_ratio + 3.0

    def _refresh(self, dx: np.ndarray, p: np.ndarray, load: np.ndarray, dt: float):
        """Refactorise J at the current iterate and return its Newton increment and norm."""
        self._timed_factorize(self.x + dx, dt)
        delta = self._increment(dx, p, load, dt)
        if delta is None:
            raise SimulationDiverged(f"{self._name}: inverted elements at "
                                     f"t = {self.time + dt:.6g} s")
        return delta, float(np.max(np.abs(delta)))

    def _newton(self, dt: float, target: np.ndarray, load: np.ndarray):
        """Damped (modified) Newton on the free DOFs with Deuflhard's monotonicity test.

        A trial x + lam * delta is accepted when its own increment (computed with the same
        matrix, so it is also the next Newton increment) is smaller than (1 - lam / 4) |delta|;
        otherwise lam is halved. The matrix is refactorised at the current iterate when the
        contraction is slow or a trial fails with a matrix from an earlier iterate.
        """
        fixed, free = self.fixed_nodes, self._free
        p = self._inertia_offset(dt)
        dx = self._predictor(dt)
        dx[fixed] = target - self.x[fixed]
        fresh = False
        delta = self._increment(dx, p, load, dt)
        if delta is None:  # the predictor inverts an element: start from the fixed motion only
            dx = np.zeros_like(dx)
            dx[fixed] = target - self.x[fixed]
            delta = self._increment(dx, p, load, dt)
        if delta is None:
            raise SimulationDiverged(f"{self._name}: the prescribed motion inverts elements at "
                                     f"t = {self.time + dt:.6g} s")
        norm = float(np.max(np.abs(delta))) if delta.size else 0.0
        iterations = 0
        since_factorization = 0
        lam = 1.0
        # The previous step's rate, made conservative as Hairer and Wanner do (theta^0.8 > theta).
        theta = None if self._theta is None else self._theta ** 0.8
        while not self._converged(norm, theta):
            if iterations >= self.max_iterations:
                raise SimulationDiverged(
                    f"{self._name}: Newton did not converge in {self.max_iterations} iterations at "
                    f"t = {self.time + dt:.6g} s (last increment {norm:.3g} mm)")
            iterations += 1
            trial = dx.copy()
            trial.reshape(-1)[free] += lam * delta
            new_delta = self._increment(trial, p, load, dt)
            new_norm = np.inf if new_delta is None else float(np.max(np.abs(new_delta)))
            # An increment already below the tolerance is accepted even if not monotone: at that
            # size round-off, not the matrix, sets the ratio.
            if new_norm <= (1.0 - 0.25 * lam) * norm or new_norm <= self.newton_tol_mm:
                rate = new_norm / norm
                theta = rate if lam == 1.0 else max(rate, theta or 0.0)
                dx, delta, norm = trial, new_delta, new_norm
                fresh = False
                since_factorization += 1
                lam = min(1.0, 2.0 * lam)
                if not self._converged(norm, theta) and (
                        self.full_newton or since_factorization >= self.refactor_after
                        or self._refactor_pays(rate, norm)):
                    delta, norm = self._refresh(dx, p, load, dt)
                    fresh, since_factorization = True, 0
            elif not fresh:
                delta, norm = self._refresh(dx, p, load, dt)
                fresh, since_factorization, lam = True, 0, 1.0
            else:
                lam *= 0.5
                if lam < 1.0 / 64.0:
                    raise SimulationDiverged(
                        f"{self._name}: Newton line search failed at t = {self.time + dt:.6g} s "
                        f"(increment {norm:.3g} mm)")
        # The pending increment passes the stop test: apply it (it is already computed).
        dx.reshape(-1)[free] += delta
        self._theta = theta
        return dx, iterations, norm

    def energy(self) -> tuple[float, float]:
        """(kinetic, elastic) energy of the current state, uJ (= mN mm)."""
        if self.x is None:
            raise NotResetError(f"{type(self).__name__}.energy() called before reset()")
        return self.model.kinetic_energy(self.v), self.model.strain_energy(self.x)


class ImplicitEuler(_ImplicitScheme):
    """Backward (implicit) Euler: first order, unconditionally stable, numerically dissipative.

    Parameters
    ----------
    model : FemModel
        The body.
    fixed_nodes : array_like of int, optional
        Dirichlet nodes, whose positions ``step()`` prescribes.
    newton_tol_mm : float, optional
        Newton stops when the largest increment is below this, mm. Default 1e-4.
    max_iterations : int, optional
        Newton iterations allowed per step before ``SimulationDiverged``. Default 40.
    refactor_after : int, optional
        Refactorise when this many iterations ran on one factorisation within a step. Default 12.
    refactor_cost_ratio : float, optional
        Cost of a factorisation in Newton iterations, for the refactorise-or-iterate decision
        (measured 2.5-4 on the tripod meshes; fixed so that results do not depend on timings).
        Default 4.
    full_newton : bool, optional
        Refactorise at every iteration (exact Newton; slow, for reference). Default False.
    newton_matrix : {"projected", "exact", "warped"}, optional
        Stiffness in J: the co-rotational tangent without its negative modes (default: positive
        definite J, and the geometric stiffness that dominates thin parts in large deflection;
        for the Neo-Hookean law its own tangent whenever J stays positive definite),
        the exact tangent of the law (J may become indefinite under compression), or the warped
        stiffness R K0 R^T (SPD but without geometric stiffness: slow for thin parts).
    rotate_factorization : bool, optional
        Reuse the factorisation through per-node rotations (default True).
    linear_solver : {"auto", "banded", "superlu"}, optional
        Factorisation of J: banded Cholesky after reverse Cuthill-McKee ordering (8-9x faster
        than SuperLU on the benchmark's meshes; falls back to SuperLU if J is not positive
        definite) or SciPy's SuperLU. "auto" (default): banded unless ``newton_matrix="exact"``.
    """

    _name = "ImplicitEuler"

    def _coefficients(self, dt):
        return dt * dt, 1.0 / dt

    def _predictor(self, dt):
        return dt * self.v + dt * dt * self.a

    def _inertia_offset(self, dt):
        return dt * self.v

    def _velocity(self, dx, dt):
        return dx / dt

    def _acceleration(self, dx, v_new, dt):
        return (v_new - self.v) / dt


class Newmark(_ImplicitScheme):
    """Newmark average acceleration (beta = 1/4, gamma = 1/2): second order, energy-conserving.

    The fixed nodes' velocities and accelerations follow the same trapezoidal relations from
    their prescribed positions.

    Parameters
    ----------
    model : FemModel
        The body.
    fixed_nodes : array_like of int, optional
        Dirichlet nodes, whose positions ``step()`` prescribes.
    newton_tol_mm : float, optional
        Newton stops when the largest increment is below this, mm. Default 1e-4.
    max_iterations : int, optional
        Newton iterations allowed per step before ``SimulationDiverged``. Default 40.
    refactor_after : int, optional
        Refactorise when this many iterations ran on one factorisation within a step. Default 12.
    refactor_cost_ratio : float, optional
        Cost of a factorisation in Newton iterations, for the refactorise-or-iterate decision
        (measured 2.5-4 on the tripod meshes; fixed so that results do not depend on timings).
        Default 4.
    full_newton : bool, optional
        Refactorise at every iteration (exact Newton; slow, for reference). Default False.
    newton_matrix : {"projected", "exact", "warped"}, optional
        Stiffness in J: the co-rotational tangent without its negative modes (default: positive
        definite J, and the geometric stiffness that dominates thin parts in large deflection;
        for the Neo-Hookean law its own tangent whenever J stays positive definite),
        the exact tangent of the law (J may become indefinite under compression), or the warped
        stiffness R K0 R^T (SPD but without geometric stiffness: slow for thin parts).
    rotate_factorization : bool, optional
        Reuse the factorisation through per-node rotations (default True).
    linear_solver : {"auto", "banded", "superlu"}, optional
        Factorisation of J: banded Cholesky after reverse Cuthill-McKee ordering (8-9x faster
        than SuperLU on the benchmark's meshes; falls back to SuperLU if J is not positive
        definite) or SciPy's SuperLU. "auto" (default): banded unless ``newton_matrix="exact"``.
    """

    _name = "Newmark"

    def _initial_acceleration(self, f_ext):
        model = self.model
        rhs = model.gravity_force() if f_ext is None else model.gravity_force() + f_ext
        out = np.zeros((model.n_nodes, 3))
        _, inverted = model._forces(self.x, self.v, model.rayleigh_stiffness, out)
        if inverted:
            raise SimulationDiverged(f"{self._name}: {inverted} inverted element(s) in x0")
        rhs = rhs - out - model.rayleigh_mass * model.mass_times(self.v)
        free = self._free
        a = np.zeros(model.n_dofs)
        if model.lumped_mass:
            a[free] = rhs.reshape(-1)[free] / model.mass_vector()[free]
        else:
            pat, data, _ = model._combined_data(self.x, free, 1.0, 0.0)
            a[free] = spla.spsolve(pat.matrix(data).tocsc(), rhs.reshape(-1)[free])
        return a.reshape(-1, 3)

    def _coefficients(self, dt):
        return 0.25 * dt * dt, 2.0 / dt

    def _predictor(self, dt):
        return dt * self.v + 0.5 * dt * dt * self.a

    def _inertia_offset(self, dt):
        return dt * self.v + 0.25 * dt * dt * self.a

    def _velocity(self, dx, dt):
        return 2.0 * dx / dt - self.v

    def _acceleration(self, dx, v_new, dt):
        return 2.0 * (v_new - self.v) / dt - self.a


def static_equilibrium(model: FemModel, fixed_nodes, fixed_positions=None, external_force=None,
                       x0=None, tol_mm: float = 1e-8, max_iterations: int = 60) -> np.ndarray:
    """Static equilibrium f_int(x) = f_g + f_ext with the fixed nodes at ``fixed_positions``.

    Newton's method on the total potential energy with a backtracking line search, the load
    applied in increments that are halved when an increment fails to converge.

    Parameters
    ----------
    model : FemModel
        The body (its gravity is included).
    fixed_nodes : array_like of int
        Dirichlet nodes (at least three non-collinear ones for a well-posed problem).
    fixed_positions : array_like, shape (k, 3), optional
        Their positions, mm; default their positions in ``x0``.
    external_force : array_like, shape (N, 3), optional
        External nodal forces, mN.
    x0 : array_like, shape (N, 3), optional
        Starting positions, mm; default the reference mesh.
    tol_mm : float, optional
        Stop when the largest Newton increment is below this, mm.
    max_iterations : int, optional
        Newton iterations allowed per load increment.

    Returns
    -------
    numpy.ndarray, shape (N, 3)
        Equilibrium positions, mm.

    Raises
    ------
    SimulationDiverged
        No equilibrium found (singular stiffness, inverted elements, non-convergence).
    """
    owner = "static_equilibrium"
    n = model.n_nodes
    fixed = _check_fixed(fixed_nodes, n, owner)
    if fixed.size == 0:
        raise ShapeError(f"The 'fixed_nodes' parameter of {owner} must hold at least one node "
                         f"(a free body has no static equilibrium)")
    x = model.mesh.nodes.copy() if x0 is None else np.array(as_array(x0, "x0", owner, (n, 3)))
    if fixed_positions is not None:
        x[fixed] = as_array(fixed_positions, "fixed_positions", owner, (fixed.size, 3))
    load = model.gravity_force()
    if external_force is not None:
        load = load + as_array(external_force, "external_force", owner, (n, 3))
    tol = check_positive(tol_mm, "tol_mm", owner)
    free = free_dofs(n, fixed)

    def potential(y, scale):
        out = np.zeros((n, 3))
        energy, inverted = model._forces(y, None, 0.0, out)
        if inverted:
            return np.inf, out
        return energy - scale * float(np.sum(load * y)), out - scale * load

    def solve_increment(y, scale):
        value, grad = potential(y, scale)
        if not np.isfinite(value):
            return None
        for _ in range(max_iterations):
            pat, data, inverted = model._combined_data(y, free, 0.0, 1.0)
            if inverted:
                return None
            g = grad.reshape(-1)[free]
            try:
                d = spla.splu(pat.matrix(data).tocsc()).solve(-g)
            except RuntimeError:
                return None
            if not np.all(np.isfinite(d)):
                return None
            if float(g @ d) >= 0.0:  # not a descent direction (indefinite K): steepest descent
                d = -g * (np.max(np.abs(d)) / max(np.max(np.abs(g)), 1e-300))
            step = 1.0
            while step > 1e-6:
                trial = y.copy()
                trial.reshape(-1)[free] += step * d
                t_value, t_grad = potential(trial, scale)
                if t_value <= value + 1e-4 * step * float(g @ d) or (
                        step == 1.0 and np.max(np.abs(d)) <= 10 * tol and np.isfinite(t_value)):
                    break
                step *= 0.5
            else:
                return None
            y, value, grad = trial, t_value, t_grad
            if step * np.max(np.abs(d)) <= tol:
                return y
        return None

    done = 0.0
    increment = 1.0
    halvings = 0
    while done < 1.0:
        target = min(1.0, done + increment)
        result = solve_increment(x, target)
        if result is None:
            halvings += 1
            if halvings > 10:
                raise SimulationDiverged(f"{owner}: no equilibrium found (load increment "
                                         f"{increment:.3g} failed at load fraction {done:.3g})")
            increment *= 0.5
            continue
        x, done = result, target
    return x
