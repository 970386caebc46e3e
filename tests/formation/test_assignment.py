"""formation.assignment: least total squared distance from followers to slots (analytic cases,
brute force on random ones, the no-crossing property), the slots as given winning ties."""

from __future__ import annotations

import itertools
import math
import random

import pytest

from formation.assignment import TIE_M2, assign


def _cost(positions, slots, a):
    return sum(sum((p - q) ** 2 for p, q in zip(positions[k], slots[j], strict=True)) for k, j in enumerate(a))


def test_a_swapped_pair_is_swapped_back():
    a = assign([(0.0, 5.0, 0.0), (0.0, -5.0, 0.0)], [(0.0, -5.0, 0.0), (0.0, 5.0, 0.0)])
    assert tuple(a) == (1, 0) and a.moved == (0, 1)
    assert a.cost_m2 == pytest.approx(0.0) and a.incumbent_cost_m2 == pytest.approx(200.0)


def test_an_already_optimal_assignment_is_kept():
    positions = [(0.0, 4.0, 0.0), (0.0, -4.0, 0.0), (0.0, 8.0, 0.0), (0.0, -8.0, 0.0)]
    slots = [(0.0, 5.0, 0.0), (0.0, -5.0, 0.0), (0.0, 10.0, 0.0), (0.0, -10.0, 0.0)]
    a = assign(positions, slots)
    assert tuple(a) == (0, 1, 2, 3) and a.moved == ()
    assert a.cost_m2 == a.incumbent_cost_m2 == pytest.approx(1 + 1 + 4 + 4)


@pytest.mark.parametrize("slots", [[(0.0, 1.0, 0.0), (0.0, -1.0, 0.0)], [(0.0, -1.0, 0.0), (0.0, 1.0, 0.0)]])
def test_ties_keep_the_slots_as_given_whatever_their_order(slots):
    # Both followers are equally far from both slots (every assignment costs the same).
    positions = [(1.0, 0.0, 0.0), (-1.0, 0.0, 0.0)]
    assert [tuple(assign(positions, slots)) for _ in range(3)] == [(0, 1)] * 3
    # Two followers on one point: the same.
    assert tuple(assign([(3.0, 3.0, 0.0)] * 2, slots)) == (0, 1)


def test_a_tie_within_the_tolerance_is_a_tie_and_beyond_it_is_not():
    slots = [(0.0, 1.0, 0.0), (0.0, -1.0, 0.0)]
    # Moving follower 0 by e along +y makes swapping better by 4e (m²).
    tie = TIE_M2 / 8.0
    assert tuple(assign([(1.0, -tie, 0.0), (-1.0, 0.0, 0.0)], slots)) == (0, 1)
    assert tuple(assign([(1.0, -0.01, 0.0), (-1.0, 0.0, 0.0)], slots)) == (1, 0)


def test_height_counts_like_the_horizontal():
    a = assign([(0.0, 0.0, 3.0), (0.0, 0.0, -3.0)], [(0.0, 0.0, -2.0), (0.0, 0.0, 2.0)])
    assert tuple(a) == (1, 0)


def test_spare_slots_stay_empty_and_too_few_is_refused():
    a = assign([(0.0, 9.0, 0.0)], [(0.0, 5.0, 0.0), (0.0, 10.0, 0.0), (0.0, -5.0, 0.0)])
    assert tuple(a) == (1,)
    assert tuple(assign([], [(1.0, 1.0, 0.0)])) == ()
    with pytest.raises(ValueError, match="2 followers but only 1 slots"):
        assign([(0.0, 0.0, 0.0)] * 2, [(1.0, 1.0, 0.0)])


@pytest.mark.parametrize("seed", range(20))
def test_random_cases_match_brute_force(seed):
    rng = random.Random(seed)
    n = rng.randint(2, 6)
    positions = [tuple(rng.uniform(-20, 20) for _ in range(3)) for _ in range(n)]
    slots = [tuple(rng.uniform(-20, 20) for _ in range(3)) for _ in range(n + rng.randint(0, 2))]
    best = min(_cost(positions, slots, p) for p in itertools.permutations(range(len(slots)), n))
    a = assign(positions, slots)
    assert len(set(a)) == n and a.cost_m2 == pytest.approx(best) == pytest.approx(_cost(positions, slots, a))


@pytest.mark.parametrize("seed", range(20))
def test_no_two_followers_flying_in_step_to_optimal_slots_come_closer_than_capt_says(seed):
    # CAPT (Turpin et al. 2014): no swap can improve the sum, i.e. (p_i - p_j)·(s_i - s_j) >= 0
    # for every pair, so on straight paths flown in step the pair stays >= min(start, slot)/√2.
    rng = random.Random(100 + seed)
    n = 8
    positions = [(rng.uniform(-30, 30), rng.uniform(-30, 30), rng.uniform(-3, 3)) for _ in range(n)]
    slots = [(rng.uniform(-30, 30), rng.uniform(-30, 30), rng.uniform(-3, 3)) for _ in range(n)]

    def closest_in_step(a):
        worst = math.inf
        for i, j in itertools.combinations(range(n), 2):
            d0 = [positions[i][k] - positions[j][k] for k in range(3)]
            d1 = [slots[a[i]][k] - slots[a[j]][k] for k in range(3)]
            worst = min(worst, min(math.dist([(1 - t) * x + t * y for x, y in zip(d0, d1, strict=True)],
                                              (0.0, 0.0, 0.0)) for t in (u / 200 for u in range(201))))
        return worst

    a = assign(positions, slots)
    delta = min(min(math.dist(positions[i], positions[j]), math.dist(slots[i], slots[j]))
                for i, j in itertools.combinations(range(n), 2))
    assert closest_in_step(a) >= delta / math.sqrt(2.0) - 1e-9
    if seed == 0:  # ... which the slots as given do not keep (the test can fail)
        assert closest_in_step(range(n)) < delta / math.sqrt(2.0)
