"""Compiled kernels of the homogeneous differentiator family, on its named records.

One sample advances every channel of the state from the previous sample time to the current one.
A differentiator owns two records (numpy structured arrays of one element, which numba reads by
field name):

* the parameters (:data:`PARAMETERS`, from :func:`pack_parameters`): scheme, size n + 1, the
  homogeneity, the gains, the gain polynomial's roots and the two maps at tau = 1. Fields hold
  ``MAX_SIZE`` entries; the first ``size`` are used. Never written by a kernel.
* the state (:func:`state_dtype`, from :func:`new_state`): ``w`` the outputs (estimates of y, y',
  ..., y^(n) at the last sample time: the state itself, except for the implicit scheme, whose
  outputs are M(tau) z, see :func:`backward_difference_map`), ``z`` the state, ``prev`` the
  previous sample (held over the interval by the explicit schemes), ``new`` the next state
  (committed only when every entry is finite, so that a failed step leaves the state untouched),
  ``work`` the scratch of the Taylor and exact schemes, and ``t`` the last sample time (s).

:func:`advance` dispatches to one kernel per scheme (:func:`euler_step`, :func:`taylor_step`,
:func:`exact_step`, :func:`implicit_step`). The maths is documented in ``docs/estimation.md``.
"""

from __future__ import annotations

import functools

import numpy as np
from numba import njit

from ..errors import ParameterError

__all__ = ["SCHEME_CODES", "MAX_SIZE", "PARAMETERS", "pack_parameters", "state_dtype", "new_state",
           "ackermann_basis", "backward_difference_map", "advance", "advance_many",
           "STATUS_OK", "STATUS_NONFINITE_INPUT", "STATUS_DIVERGED"]

SCHEME_CODES = {"euler": 0, "taylor": 1, "exact": 2, "implicit": 3}
EULER, TAYLOR, EXACT, IMPLICIT = 0, 1, 2, 3
STATUS_OK = 0
STATUS_NONFINITE_INPUT = 1
STATUS_DIVERGED = 2
#: Largest number of states n + 1 (order 8).
MAX_SIZE = 9

#: Parameter record of a differentiator.
PARAMETERS = np.dtype([
    ("scheme", np.int64),            # SCHEME_CODES
    ("size", np.int64),              # n + 1
    ("deficit", np.float64),         # 1 - alpha
    ("levant", np.bool_),            # the last exponent is zero: set-valued sign term
    ("min_decay", np.float64),       # min_j -Re r_j, the slowest decay of the gain polynomial's roots
    ("gains", np.float64, MAX_SIZE),            # k_i
    ("root_re", np.float64, MAX_SIZE),          # roots ordered for real factorisation
    ("root_im", np.float64, MAX_SIZE),          # > 0 for the first of a conjugate pair
    ("root_kind", np.float64, MAX_SIZE),        # 2 first of a pair, 1 real, 0 second of a pair
    ("basis", np.float64, (MAX_SIZE + 1, MAX_SIZE)),   # Ackermann basis V[m, i] at tau = 1
    ("bd_map", np.float64, (MAX_SIZE, MAX_SIZE)),      # backward-difference map M at tau = 1
], align=True)

# Errors below this are treated as zero: |sigma| omega^(i+1) would overflow on the way to
# |sigma|^gamma_i (for Levant omega^(n+1) = 1/|sigma|), and the injection is zero there anyway
# (or the sign term, which sign(0) = 0 drops).
_TINY = 1e-250


def ackermann_basis(order: int) -> np.ndarray:
    """V[m] = (Phi(1) - I)^m O(1)^-1 e_n for m = 0..n+1 (Ackermann's formula at tau = 1).

    The observer gain placing the eigenvalues of Phi(tau) - p c^T at the roots mu_j of
    q(z) = prod_j (z - mu_j) is p = q(Phi) O^-1 e_n. Written in x = z - 1,
    q(1 + x) = sum_m g_m x^m = prod_j (x - (mu_j - 1)), this is p_i = tau^-i sum_m g_m V[m, i],
    because Phi(tau) - I = D^-1 (Phi(1) - I) D and O(tau) = O(1) D with D = diag(tau^i).
    The shifted basis avoids the cancellation of the z basis when every mu_j is close to 1 (fast
    sampling): g_m is of order (tau omega)^(n+1-m) and V[m] vanishes below row n - m, so the
    leading term of each p_i is computed without subtracting numbers of order 1.
    """
    size = order + 1
    idx = np.arange(size)
    diff = idx[None, :] - idx[:, None]
    fact = np.array([float(np.prod(np.arange(1, max(d, 0) + 1))) for d in range(size)])
    phi = np.where(diff >= 0, 1.0 / fact[np.clip(diff, 0, size - 1)], 0.0)
    obs = np.empty((size, size))
    row = np.zeros(size)
    row[0] = 1.0
    for m in range(size):
        obs[m] = row
        row = row @ phi
    last = np.linalg.solve(obs, np.eye(size)[:, -1])
    basis = np.empty((size + 1, size))
    vec = last
    shift = phi - np.eye(size)
    for m in range(size + 1):
        basis[m] = vec
        vec = shift @ vec
    return basis


def backward_difference_map(order: int, tau: float = 1.0) -> np.ndarray:
    """M with M[i, j] = c_ij tau^(j-i), c_ij the coefficient of x^j in (-ln(1 - x))^i, for
    the differentiator's ``order`` n and the sample interval ``tau`` (s).

    Once converged on a polynomial signal, backward Euler makes z_j the j-th backward difference
    of the samples over tau^j; Newton's backward-difference formula
    tau^i y^(i)(t_k) = (-ln(1 - nabla))^i y_k, truncated at nabla^n, turns them into derivatives
    at t_k, exactly for polynomials of degree <= n (e.g. w_1 = z_1 + tau z_2 / 2).
    """
    size = order + 1
    series = np.array([0.0] + [1.0 / j for j in range(1, size)])
    power = np.zeros(size)
    power[0] = 1.0
    out = np.zeros((size, size))
    for i in range(size):
        for j in range(i, size):
            out[i, j] = power[j] * tau ** (j - i)
        power = np.convolve(power, series)[:size]
    return out


@functools.lru_cache(maxsize=None)
def _unit_maps(order: int) -> np.ndarray:
    """Ackermann basis and backward-difference map at tau = 1, raveled (read-only): they depend
    on the order only, and every differentiator reset packs them (about 0.15 ms to rebuild)."""
    maps = np.concatenate((ackermann_basis(order).ravel(), backward_difference_map(order).ravel()))
    maps.flags.writeable = False
    return maps


def state_dtype(size: int, channels: int) -> np.dtype:
    """State record of a differentiator with ``size`` = n + 1 states and ``channels`` channels.

    Parameters
    ----------
    size : int
        Number of states, order + 1.
    channels : int
        Number of signals differentiated side by side.
    """
    return _state_dtype(int(size), int(channels))


@functools.lru_cache(maxsize=None)
def _state_dtype(size: int, channels: int) -> np.dtype:
    return np.dtype([("w", np.float64, (size, channels)), ("z", np.float64, (size, channels)),
                     ("new", np.float64, (size, channels)), ("prev", np.float64, channels),
                     ("work", np.float64, 2 * (size + 1)), ("t", np.float64)], align=True)


def new_state(size: int, channels: int) -> np.ndarray:
    """A zeroed state record (array of one element) of :func:`state_dtype`.

    Parameters
    ----------
    size : int
        Number of states, order + 1.
    channels : int
        Number of signals.
    """
    return np.zeros(1, state_dtype(size, channels))


def pack_parameters(gains: np.ndarray, alpha: float, roots: np.ndarray, scheme: str) -> np.ndarray:
    """The parameter record (:data:`PARAMETERS`, array of one element) of a differentiator.

    Parameters
    ----------
    gains : ndarray (n + 1,)
        k_0..k_n, signal units^(1 - gamma_i) / s^(i+1).
    alpha : float
        Homogeneity parameter.
    roots : ndarray (n + 1,) complex
        Roots of the gain polynomial s^(n+1) + k_0 s^n + ... + k_n, 1/s.
    scheme : {"euler", "taylor", "exact", "implicit"}
        Discretisation.
    """
    size = gains.size
    tol = 1e-12 * max(1.0, float(np.max(np.abs(roots))))
    real = sorted((r for r in roots if abs(r.imag) <= tol), key=lambda r: r.real)
    upper = sorted((r for r in roots if r.imag > tol), key=lambda r: r.real)
    re, im, kind = [], [], []
    for r in upper:
        re += [r.real, r.real]
        im += [r.imag, -r.imag]
        kind += [2.0, 0.0]
    for r in real:
        re.append(r.real)
        im.append(0.0)
        kind.append(1.0)
    if len(re) != size:
        raise ParameterError("the gain polynomial's roots do not pair into conjugates")
    prm = np.zeros(1, PARAMETERS)
    p = prm[0]
    p["scheme"] = SCHEME_CODES[scheme]
    p["size"] = size
    p["deficit"] = 1.0 - alpha
    p["levant"] = abs(1.0 - size * (1.0 - alpha)) < 1e-12
    p["min_decay"] = float(np.min(-roots.real))
    p["gains"][:size] = gains
    p["root_re"][:size] = re
    p["root_im"][:size] = im
    p["root_kind"][:size] = kind
    maps = _unit_maps(size - 1)
    p["basis"][:size + 1, :size] = maps[:(size + 1) * size].reshape(size + 1, size)
    p["bd_map"][:size, :size] = maps[(size + 1) * size:].reshape(size, size)
    return prm


@njit(cache=True, inline="always")
def _pow_scale(sigma, deficit):
    """omega = |sigma|^-(1-alpha): |z_0 - y|^gamma_i = |z_0 - y| omega^(i+1)."""
    if deficit == 0.0:
        return 1.0
    return abs(sigma) ** (-deficit)


@njit(cache=True)
def _solve_levant_polynomial(r, tau, gains, size):
    """x > 0 with x + sum_(i<n) c_i x^((n-i)/(n+1)) = r, through u = x^(1/(n+1)).

    p(u) = u^(n+1) + sum_i c_i u^(n-i) - r is increasing and convex on u > 0: Newton started
    above the root (each term alone bounds it) descends monotonically, with Horner evaluations.
    """
    n = size - 1
    u = r ** (1.0 / size)
    for i in range(n):
        bound = (r / (tau ** (i + 1) * gains[i])) ** (1.0 / (n - i))
        if bound < u:
            u = bound
    for _ in range(100):
        p = 1.0
        dp = 0.0
        for i in range(n):
            dp = dp * u + p
            p = p * u + tau ** (i + 1) * gains[i]
        # p, dp now hold u^n + c_0 u^(n-1) + ... + c_(n-1) and its derivative; one more Horner step
        dp = dp * u + p
        p = p * u - r
        if p <= 0.0:
            break
        step = p / dp
        u -= step
        if step <= 1e-15 * u:
            break
    return u ** size


@njit(cache=True)
def _solve_implicit(s, tau, gains, size, deficit, levant):
    """sigma solving sigma + sum_i tau^(i+1) k_i ceil(sigma)^gamma_i = s (set-valued sign term).

    Returns (sigma, sign_value): sign_value is the selection of Sign(sigma) used by the last row
    when the differentiator is Levant's (it lies in [-1, 1] when sigma = 0).
    """
    last = size - 1
    c_last = tau ** size * gains[last]
    if levant and abs(s) <= c_last:
        return 0.0, s / c_last
    sgn = 1.0 if s > 0.0 else -1.0
    r = abs(s) - (c_last if levant else 0.0)
    if r == 0.0:
        return 0.0, sgn
    count = last if levant else size
    if deficit == 0.0:
        total = 1.0
        for i in range(count):
            total += tau ** (i + 1) * gains[i]
        return sgn * r / total, sgn
    if levant:
        return sgn * _solve_levant_polynomial(r, tau, gains, size), sgn
    # H(v) = h(e^v) = e^v + sum c_i e^(gamma_i v) is increasing and convex in v = ln x, so Newton
    # started above the root descends to it monotonically. Each term alone bounds the root:
    # x <= r and x <= (r / c_i)^(1 / gamma_i).
    x = r
    for i in range(count):
        ci = tau ** (i + 1) * gains[i]
        bound = (r / ci) ** (1.0 / (1.0 - (i + 1) * deficit))
        if bound < x:
            x = bound
    v = np.log(x)
    for _ in range(100):
        x = np.exp(v)
        omega = np.exp(-deficit * v)
        h = x
        dh = x
        pw = 1.0
        for i in range(count):
            pw *= omega
            term = tau ** (i + 1) * gains[i] * x * pw
            h += term
            dh += (1.0 - (i + 1) * deficit) * term
        f = h - r
        if f <= 0.0:
            break
        step = f / dh
        v -= step
        if step <= 1e-15:
            x = np.exp(v)
            break
    return sgn * x, sgn


@njit(cache=True)
def _inject(p, s, c, sigma, tau):
    """new_i -= tau k_i omega^(i+1) sigma: the homogeneous injection of the explicit schemes."""
    omega = _pow_scale(sigma, p.deficit)
    pw = 1.0
    for i in range(p.size):
        pw *= omega
        s.new[i, c] -= tau * p.gains[i] * pw * sigma


@njit(cache=True)
def _propagate_taylor(p, s, c):
    """new = Phi(tau) z, the chain of integrators propagated exactly (coefficients in work)."""
    size = p.size
    for i in range(size):
        acc = 0.0
        for j in range(i, size):
            acc += s.work[size + 1 + j - i] * s.z[j, c]
        s.new[i, c] = acc


@njit(cache=True)
def _taylor_coefficients(s, size, tau):
    """work[size + 1 + j] = tau^j / j!."""
    coef = 1.0
    for j in range(size):
        s.work[size + 1 + j] = coef
        coef *= tau / (j + 1)


@njit(cache=True)
def euler_step(p, s, y, tau):
    """The paper's explicit Euler: new = z + tau (z_(i+1) - k_i ceil(z_0 - prev)^gamma_i)."""
    size = p.size
    for c in range(s.z.shape[1]):
        sigma = s.z[0, c] - s.prev[c]
        for i in range(size):
            acc = s.z[i, c]
            if i + 1 < size:
                acc += tau * s.z[i + 1, c]
            s.new[i, c] = acc
        if abs(sigma) >= _TINY:
            _inject(p, s, c, sigma, tau)


@njit(cache=True)
def taylor_step(p, s, y, tau):
    """Euler with the chain of integrators propagated exactly (Livne and Levant)."""
    _taylor_coefficients(s, p.size, tau)
    for c in range(s.z.shape[1]):
        sigma = s.z[0, c] - s.prev[c]
        _propagate_taylor(p, s, c)
        if abs(sigma) >= _TINY:
            _inject(p, s, c, sigma, tau)


@njit(cache=True)
def _exact_gain_polynomial(p, s, x):
    """work[0..size] = q(1 + x) = prod_j (x - d_j), d_j = exp(x r_j) - 1 (expm1: no cancellation)."""
    size = p.size
    work = s.work
    for m in range(size + 1):
        work[m] = 0.0
    work[0] = 1.0
    degree = 0
    deadbeat = x * p.min_decay > 700.0
    for j in range(size):
        kind = p.root_kind[j]
        if kind == 0.0:
            continue
        if kind == 1.0:
            d = -1.0 if deadbeat else np.expm1(x * p.root_re[j])
            # multiply q by (x - d)
            for m in range(degree + 1, 0, -1):
                work[m] = work[m - 1] - d * work[m]
            work[0] = -d * work[0]
            degree += 1
        else:
            if deadbeat:
                a1, a0 = 2.0, 1.0
            else:
                growth = np.expm1(x * p.root_re[j])
                b = x * p.root_im[j]
                sin_half = np.sin(0.5 * b)
                cos_half = np.cos(0.5 * b)
                versine = 2.0 * sin_half * sin_half  # 1 - cos b, without cancellation
                re_d = growth * (1.0 - versine) - versine
                im_d = (1.0 + growth) * 2.0 * sin_half * cos_half
                a1 = -2.0 * re_d
                a0 = re_d * re_d + im_d * im_d
            # multiply q by (x^2 + a1 x + a0)
            for m in range(degree + 2, 1, -1):
                work[m] = work[m - 2] + a1 * work[m - 1] + a0 * work[m]
            work[1] = a1 * work[0] + a0 * work[1]
            work[0] = a0 * work[0]
            degree += 2


@njit(cache=True)
def exact_step(p, s, y, tau):
    """Eigenvalue mapping (Koch and Reichhartinger): Phi(tau) z with the error map's eigenvalues
    placed at exp(tau omega r_j), bounded for any k_0 tau."""
    size = p.size
    _taylor_coefficients(s, size, tau)
    for c in range(s.z.shape[1]):
        sigma = s.z[0, c] - s.prev[c]
        _propagate_taylor(p, s, c)
        if abs(sigma) < _TINY:
            continue
        _exact_gain_polynomial(p, s, tau * _pow_scale(sigma, p.deficit))
        scale_i = 1.0
        for i in range(size):
            gain = 0.0
            for m in range(size + 1):
                gain += s.work[m] * p.basis[m, i]
            s.new[i, c] -= gain * scale_i * sigma
            scale_i /= tau


@njit(cache=True)
def implicit_step(p, s, y, tau):
    """Implicit (backward) Euler, the injection at the new error with the set-valued sign term."""
    size = p.size
    for c in range(s.z.shape[1]):
        w_next = 0.0
        for i in range(size - 1, -1, -1):
            w_next = s.z[i, c] + tau * w_next
            s.new[i, c] = w_next
        sigma, sign_value = _solve_implicit(s.new[0, c] - y[c], tau, p.gains, size, p.deficit,
                                            p.levant)
        if abs(sigma) < _TINY:
            sigma = 0.0
        omega = _pow_scale(sigma, p.deficit) if sigma != 0.0 else 0.0
        u_next = 0.0
        for i in range(size - 1, -1, -1):
            if p.levant and i == size - 1:
                v = p.gains[i] * sign_value
            elif sigma == 0.0:
                v = 0.0
            else:
                v = p.gains[i] * sigma * omega ** (i + 1)
            u_next = v + tau * u_next
            s.new[i, c] -= tau * u_next


@njit(cache=True)
def _commit(p, s, y, tau):
    """Take ``new`` as the state when it is finite (False otherwise); outputs w = z, or M(tau) z
    for the implicit scheme."""
    size = p.size
    channels = s.z.shape[1]
    for c in range(channels):
        for i in range(size):
            if not np.isfinite(s.new[i, c]):
                return False
    for c in range(channels):
        for i in range(size):
            s.z[i, c] = s.new[i, c]
        s.prev[c] = y[c]
        for i in range(size):
            if p.scheme != IMPLICIT:
                s.w[i, c] = s.z[i, c]
                continue
            acc = 0.0
            pw = 1.0
            for j in range(i, size):
                acc += p.bd_map[i, j] * pw * s.z[j, c]
                pw *= tau
            s.w[i, c] = acc
    return True


@njit(cache=True)
def advance(prm, st, y, t):
    """Advance every channel to the sample ``y`` taken at ``t`` (s, after ``st.t``); a status code."""
    p = prm[0]
    s = st[0]
    for c in range(y.shape[0]):
        if not np.isfinite(y[c]):
            return STATUS_NONFINITE_INPUT
    tau = t - s.t
    scheme = p.scheme
    if scheme == EULER:
        euler_step(p, s, y, tau)
    elif scheme == TAYLOR:
        taylor_step(p, s, y, tau)
    elif scheme == EXACT:
        exact_step(p, s, y, tau)
    else:
        implicit_step(p, s, y, tau)
    if not _commit(p, s, y, tau):
        return STATUS_DIVERGED
    s.t = t
    return STATUS_OK


@njit(cache=True)
def advance_many(prm, st, ys, times, out):
    """Advance through every row of ``ys`` (times ``times``, s), storing the outputs in ``out``.

    Returns the index of the first failing sample (with the status in the second slot), or -1.
    """
    s = st[0]
    for k in range(ys.shape[0]):
        status = advance(prm, st, ys[k], times[k])
        if status != STATUS_OK:
            return k, status
        out[k] = s.w
    return -1, 0
