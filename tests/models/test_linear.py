"""The model protocol checker, on the shipped models and on a broken one."""

from __future__ import annotations

import numpy as np
import pytest

from gmfloc.models import LinearGaussian, Tricyclist, check_model, wrap_angle
from gmfloc.models.tricyclist import X0
from oracles import F2, H2, Q2, R2


def test_shipped_models_pass_the_checker():
    check_model(LinearGaussian(F2, Q2, H2, R2), np.zeros((4, 2)))
    x = np.tile(X0, (5, 1))
    for k in (1, 2, 4):  # channel 0, no channel, channel 1
        check_model(Tricyclist(), x, k)


class BrokenH(LinearGaussian):
    def h(self, x, k, context=None):
        return (x @ self._H.T)[:, 0]  # (N,) instead of (N, m)


def test_checker_names_the_broken_function():
    with pytest.raises(ValueError, match=r"model\.h: expected shape \(4, 1\), got \(4,\)"):
        check_model(BrokenH(F2, Q2, H2, R2), np.zeros((4, 2)))
    with pytest.raises(ValueError, match="x: expected shape"):
        check_model(LinearGaussian(F2, Q2, H2, R2), np.zeros((4, 3)))


def test_wrap_angle_range():
    a = np.array([np.pi, -np.pi, 3 * np.pi, 0.1, -3.0 * np.pi / 2])
    w = wrap_angle(a)
    assert np.all(w > -np.pi) and np.all(w <= np.pi)
    np.testing.assert_allclose(w, [np.pi, np.pi, np.pi, 0.1, np.pi / 2])
