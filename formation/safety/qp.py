"""The filter's QP, assembled directly in compressed-sparse-column form and solved by OSQP, with
a solver kept between control ticks (``SolverCache``).

    minimise ½|x|² - target·x   subject to   lower <= A x <= upper

``x`` stacks the free vehicles' velocities (NED m/s, vehicle-major: column ``3 v + axis``). The
rows of ``A`` are, in order: the barrier rows (``p``), four directions of the horizontal speed
octagon and the vertical per vehicle (``5 k``), the reach box per axis (``3 k``).

Why CSC by hand: scipy's COO -> CSC conversion (index dtypes, format checks, duplicate sums) cost
more than OSQP's own set-up at 100 vehicles. Why a cache: two consecutive ticks of one conflict
usually have the same rows and free vehicles; OSQP then takes the new numbers (``update``) and
starts from the last primal and dual solution instead of factorising a new problem. The output is
the same QP's solution either way, to the solver's tolerance (``eps_abs``): the cache changes
only how fast it is found.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from formation.safety.barrier import FloatArray, IntArray

__all__ = ["CHECK_M_S", "Qp", "SolverCache", "assemble", "solve"]

_OCTAGON = np.array([[math.cos(a), math.sin(a), 0.0] for a in np.arange(4) * math.pi / 4.0])
_LIMITS = np.concatenate([_OCTAGON, [[0.0, 0.0, 1.0]]])  # the speed rows' directions: octagon, vertical
INSCRIBED = math.cos(math.pi / 8.0)  # the octagon's apothem / the circle's radius: never faster than the limit
CHECK_M_S = 1e-3  # a solution may miss a row by the solver's tolerance, not more
_SETTINGS = {"verbose": False, "polishing": True, "eps_abs": 1e-4, "eps_rel": 1e-4, "max_iter": 4000,
             "warm_starting": True}


@dataclass(frozen=True)
class Qp:
    """One QP: ``k`` free vehicles, ``A`` in CSC (``indptr`` (3k+1,), ``indices``, ``data``: rows
    ascending within each column), bounds (m/s, ±inf where open) and the target velocities (3k,)."""

    k: int
    indptr: IntArray
    indices: IntArray
    data: FloatArray
    lower: FloatArray
    upper: FloatArray
    target: FloatArray

    @property
    def m(self) -> int:
        return len(self.lower)

    def product(self, x: FloatArray) -> FloatArray:
        """``A x`` (m/s per row)."""
        per_entry = self.data * np.repeat(x, np.diff(self.indptr))
        return np.bincount(self.indices, weights=per_entry, minlength=self.m).astype(np.float64)


def assemble(vi: IntArray, vj: IntArray, normal: FloatArray, bound_m_s: FloatArray, speed_m_s: FloatArray,
             vz_m_s: FloatArray, vel_m_s: FloatArray, reach_m_s: FloatArray, target_m_s: FloatArray) -> Qp:
    """The QP of ``p`` barrier rows ``n·(x_vi - x_vj) >= bound`` over ``k`` free vehicles (``vi``,
    ``vj``: their indices 0..k-1, or -1 for a vehicle held constant, already folded into the
    bound), each inside its speed limits (``speed_m_s`` horizontal, ``vz_m_s`` vertical) and
    within ``reach_m_s`` per axis of its velocity ``vel_m_s`` (k, 3); closest to ``target_m_s`` (k, 3)."""
    k, p = len(speed_m_s), len(bound_m_s)
    rows, cols, vals = [], [], []
    for side, sign in ((vi, 1.0), (vj, -1.0)):
        on = side >= 0
        rr = np.flatnonzero(on)
        for axis in range(3):
            rows.append(rr)
            cols.append(3 * side[on] + axis)
            vals.append(sign * normal[on, axis])
    vehicles = np.arange(k)
    for d, direction in enumerate(_LIMITS):
        for axis in range(3):
            if direction[axis] != 0.0:  # (cos(π/2) is not: the octagon's north-east row keeps its tiny north entry)
                rows.append(p + d * k + vehicles)
                cols.append(3 * vehicles + axis)
                vals.append(np.full(k, direction[axis]))
    base = p + len(_LIMITS) * k
    rows.append(base + np.arange(3 * k))
    cols.append(np.arange(3 * k))
    vals.append(np.ones(3 * k))
    r, c, v = np.concatenate(rows), np.concatenate(cols), np.concatenate(vals)
    order = np.lexsort((r, c))  # column-major, rows ascending: the canonical CSC (no (row, col) repeats)
    indptr = np.zeros(3 * k + 1, dtype=np.intp)
    np.cumsum(np.bincount(c, minlength=3 * k), out=indptr[1:])
    speed = np.concatenate([np.tile(speed_m_s * INSCRIBED, 4), vz_m_s])
    vel = vel_m_s.reshape(-1)
    reach = np.repeat(reach_m_s, 3)
    lower = np.concatenate([bound_m_s, -speed, vel - reach])
    upper = np.concatenate([np.full(p, np.inf), speed, vel + reach])
    return Qp(k, indptr, r[order].astype(np.intp), v[order], lower, upper, target_m_s.reshape(-1))


@dataclass
class SolverCache:
    """The OSQP solver of the last QP solved, kept for the next tick's if it has the same sparsity
    pattern (same rows, same free vehicles, same order). Owned by whoever calls the filter (the
    mission's ``SafetyLog``: one per flight), never shared between flights; ``hits`` and
    ``misses`` count set-ups saved and made."""

    pattern: tuple[int, bytes, bytes] | None = None
    solver: Any = None
    hits: int = 0
    misses: int = 0
    identities: dict[int, Any] = field(default_factory=dict)

    def clear(self) -> None:
        self.pattern, self.solver = None, None


def solve(qp: Qp, warm_m_s: FloatArray | None, cache: SolverCache | None) -> NDArray[np.float64] | None:
    """``qp``'s solution (k, 3) m/s, or None if infeasible, unsolved, or it misses a row by more
    than ``CHECK_M_S``. ``warm_m_s`` (k, 3, NaN where unknown): the primal warm start of a new
    solver (a kept one starts from its own last solution). Without a ``cache`` every call sets a
    solver up afresh."""
    # OSQP and scipy.sparse are imported on the first solve, not with the module: a run in which
    # nobody comes near never pays their ~0.2 s of import (every gcs start did).
    import osqp
    import scipy.sparse as sp

    n = 3 * qp.k
    pattern = (n, qp.indptr.tobytes(), qp.indices.tobytes())
    solver = None
    if cache is not None and cache.pattern == pattern:
        solver = cache.solver
        solver.update(q=-qp.target, l=qp.lower, u=qp.upper, Ax=qp.data)
        cache.hits += 1
    else:
        eye = cache.identities.get(n) if cache is not None else None
        if eye is None:
            eye = sp.identity(n, format="csc")
            if cache is not None:
                cache.identities = {n: eye}
        a = sp.csc_matrix((qp.data, qp.indices, qp.indptr), shape=(qp.m, n))
        # The algebra named: else each call probes (and fails to import) the CUDA and MKL builds.
        solver = osqp.OSQP(algebra="builtin")
        solver.setup(eye, -qp.target, a, qp.lower, qp.upper, **_SETTINGS)
        if warm_m_s is not None:
            x0 = warm_m_s.reshape(-1)
            solver.warm_start(x=np.where(np.isfinite(x0), x0, qp.target))
        if cache is not None:
            cache.pattern, cache.solver = pattern, solver
            cache.misses += 1
    res = solver.solve(raise_error=False)
    if res.info.status_val != int(osqp.SolverStatus.OSQP_SOLVED) or res.x is None or not np.all(np.isfinite(res.x)):
        if cache is not None:
            cache.clear()  # a failed solve's iterates are no warm start
        return None
    x = np.asarray(res.x, dtype=np.float64)
    ax = qp.product(x)
    if np.any(ax < qp.lower - CHECK_M_S) or np.any(ax > qp.upper + CHECK_M_S):
        return None
    return x.reshape(qp.k, 3)
