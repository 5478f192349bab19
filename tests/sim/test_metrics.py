import math

import numpy as np
import pytest

from swarm_mission.sim.metrics import (interquartile, mapping_error, median, percentile, relative_completion_time,
                                       rmse, success_rate)


def test_tau_by_hand():
    assert relative_completion_time(36.0, 29.8) == pytest.approx((36.0 - 29.8) / 29.8)
    assert relative_completion_time(29.8, 29.8) == 0.0
    assert relative_completion_time(None, 29.8) is None  # a timeout is a failure, not a number


def test_rmse_by_hand():
    # errors 1, -1, 3, 1 -> mean square (1 + 1 + 9 + 1) / 4 = 3
    assert rmse([1, 1, 3, 1], [0, 2, 0, 0]) == pytest.approx(math.sqrt(3))
    assert rmse([0.5, 0.5], [0.5, 0.5]) == 0.0
    with pytest.raises(ValueError):
        rmse([1, 2], [1, 2, 3])


def test_mapping_error_calls_predict_on_the_grid():
    grid = np.array([[0.0, 0.0], [1.0, 0.0], [0.0, 1.0], [1.0, 1.0]])
    truth = grid.sum(axis=1)  # 0, 1, 1, 2
    assert mapping_error(lambda p: p.sum(axis=1), grid, truth) == 0.0
    # a constant-1 model errs by -1, 0, 0, 1 -> sqrt(2/4)
    assert mapping_error(lambda p: np.ones(len(p)), grid, truth) == pytest.approx(math.sqrt(0.5))


def test_order_statistics():
    assert median([3.0, 1.0, 2.0]) == 2.0
    assert percentile(list(range(101)), 95) == pytest.approx(95.0)
    assert percentile([], 50) is None
    assert interquartile([1, 2, 3, 4, 5]) == (2.0, 4.0)
    assert interquartile([]) is None
    assert success_rate([True, False, True, True]) == 0.75
    assert success_rate([]) is None
