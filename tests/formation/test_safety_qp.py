"""The filter's QP (formation.safety.qp): the CSC it assembles by hand is the matrix scipy would
make from the same entries, and a solver kept between ticks (``SolverCache``) gives the answer a
fresh one gives, to the solver's tolerance, while it saves the set-ups."""

from __future__ import annotations

import math

import numpy as np
import pytest
import scipy.sparse as sp

from formation.safety import FleetState, SafetyParams, SolverCache, filter_velocities
from formation.safety.qp import CHECK_M_S, assemble, solve


def _random_qp(rng: np.random.Generator, k: int = 6, p: int = 9):
    vi = rng.integers(-1, k, p)
    vj = np.where(vi >= 0, (vi + 1 + rng.integers(0, k - 1, p)) % k, rng.integers(0, k, p))
    normal = rng.normal(size=(p, 3))
    normal /= np.linalg.norm(normal, axis=1, keepdims=True)
    return assemble(vi, vj, normal, rng.uniform(-1.0, 0.0, p), np.full(k, 3.0), np.full(k, 1.0),
                    rng.uniform(-1.0, 1.0, (k, 3)), np.full(k, 1.25), rng.uniform(-3.0, 3.0, (k, 3))), vi, vj, normal


def test_the_hand_made_csc_is_scipys_canonical_matrix_of_the_same_rows():
    """Barrier rows n·(x_vi - x_vj) (a held side, -1, contributes nothing), then the octagon and
    vertical speed rows per vehicle, then the reach box: compared entry by entry with a dense
    matrix written out independently, and the format is canonical (sorted, no duplicates)."""
    qp, vi, vj, normal = _random_qp(np.random.default_rng(3))
    k, p = qp.k, len(vi)
    dense = np.zeros((p + 8 * k, 3 * k))
    for r in range(p):
        if vi[r] >= 0:
            dense[r, 3 * vi[r]:3 * vi[r] + 3] += normal[r]
        if vj[r] >= 0:
            dense[r, 3 * vj[r]:3 * vj[r] + 3] -= normal[r]
    for v in range(k):
        for d in range(4):  # the octagon's directions 0, 45, 90, 135 degrees from north
            dense[p + d * k + v, 3 * v:3 * v + 2] = (math.cos(d * math.pi / 4), math.sin(d * math.pi / 4))
        dense[p + 4 * k + v, 3 * v + 2] = 1.0
    dense[p + 5 * k:, :] = np.eye(3 * k)
    a = sp.csc_matrix((qp.data, qp.indices, qp.indptr), shape=(qp.m, 3 * k))
    assert a.has_canonical_format
    np.testing.assert_array_equal(a.toarray(), dense)
    x = np.random.default_rng(4).normal(size=3 * k)
    np.testing.assert_allclose(qp.product(x), dense @ x, atol=1e-12)


def test_a_kept_solver_gives_a_fresh_solvers_answer_and_counts_what_it_saved():
    """The same pattern twice with new numbers: the second solve is an update of the kept solver
    (a hit) and agrees with a fresh solver on the new numbers to the solver's tolerance; a new
    pattern sets up again (a miss)."""
    rng = np.random.default_rng(11)
    qp, *_ = _random_qp(rng)
    cache = SolverCache()
    first = solve(qp, None, cache)
    assert first is not None and (cache.hits, cache.misses) == (0, 1)
    moved = type(qp)(qp.k, qp.indptr, qp.indices, qp.data * 0.97, qp.lower - 0.05, qp.upper + 0.05, qp.target + 0.3)
    kept = solve(moved, None, cache)
    fresh = solve(moved, None, None)
    assert kept is not None and fresh is not None and cache.hits == 1
    np.testing.assert_allclose(kept, fresh, atol=CHECK_M_S)
    other, *_ = _random_qp(rng, k=5, p=7)
    assert solve(other, None, cache) is not None and cache.misses == 2


def test_the_filter_with_a_cache_flies_the_same_as_without():
    """Two vehicles closing head-on over ten ticks (the filter's answer flown): with one cache
    for the flight the answers are a fresh solver's within the tolerance, and it was reused."""
    params = SafetyParams()
    cache = SolverCache()
    pos = np.array([[0.0, 0.0, -5.0], [0.0, 7.0, -5.0]])
    vel = np.zeros((2, 3))
    for _ in range(10):
        s = FleetState(pos, vel, np.array([[0.0, 3.0, 0.0], [0.0, -3.0, 0.0]]), np.ones(2, bool),
                       np.full(2, 3.0), np.full(2, 1.0), np.full(2, 2.5))
        with_cache = filter_velocities(s, params, cache=cache)
        fresh = filter_velocities(s, params)
        assert with_cache.solved and fresh.solved
        np.testing.assert_allclose(with_cache.velocity_m_s, fresh.velocity_m_s, atol=CHECK_M_S)
        vel = vel + np.clip(fresh.velocity_m_s - vel, -0.125, 0.125)
        pos = pos + vel * 0.05
    assert cache.hits > 0


@pytest.mark.parametrize("k", [1, 4])
def test_a_qp_with_only_its_boxes_is_the_target_clipped(k):
    """No barrier row (every one implied by the boxes): the answer is the target inside the
    reach box and the speed limits."""
    empty = np.zeros(0, dtype=np.intp)
    target = np.tile([4.0, -0.5, 0.2], (k, 1))
    qp = assemble(empty, empty, np.zeros((0, 3)), np.zeros(0), np.full(k, 3.0), np.full(k, 1.0), np.zeros((k, 3)),
                  np.full(k, 1.25), target)
    x = solve(qp, None, None)
    assert x is not None
    np.testing.assert_allclose(x, np.tile([1.25, -0.5, 0.2], (k, 1)), atol=1e-3)
