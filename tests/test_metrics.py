import numpy as np
import pytest

from dpp import Trajectory
from dpp.metrics import (
    accumulated_deceptiveness,
    cost_ratio,
    last_deceptive_point,
    p_true_at_fractions,
    prefix_index,
    steps_after_ldp,
    truthful_fractions,
)


def test_steps_after_ldp_hand_computed():
    # rows: prior, then after each of 4 moves; true goal 0
    post = np.array([[0.5, 0.5], [0.4, 0.6], [0.6, 0.4], [0.5, 0.5], [0.7, 0.3], [0.9, 0.1]])
    assert steps_after_ldp(post, 0) == 2  # steps 4 and 5; step 3 is a tie, which is deceptive
    assert last_deceptive_point(post, 0) == 3
    assert steps_after_ldp(post, 1) == 0
    assert steps_after_ldp(np.array([[0.5, 0.5], [0.9, 0.1]]), 0) == 1


def test_fractions_and_accumulated_deceptiveness():
    post = np.stack([np.linspace(0, 1, 11), 1 - np.linspace(0, 1, 11)], axis=1)  # T = 10
    assert prefix_index(10, 0.3) == 3 and prefix_index(7, 0.5) == 3
    np.testing.assert_allclose(p_true_at_fractions(post, 0), np.linspace(0, 0.9, 10))
    assert accumulated_deceptiveness(post, 0) == pytest.approx(10 - 4.5)


def test_cost_ratio_and_truthful_fractions():
    t = Trajectory.from_cells([(0, 0), (1, 1), (2, 1)])
    assert cost_ratio(t, 2.0, diagonal_cost=1.5) == pytest.approx(1.25)
    assert truthful_fractions([True, False, False, True]) == (0.5, 0.5)
    with pytest.raises(ValueError):
        cost_ratio(t, 0.0)
