"""The statistics of :mod:`dpp.stats` against independent oracles (scipy, hand-computed values)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from dpp.errors import DPPError
from dpp.stats import paired_t_interval, wilson_interval


@pytest.mark.parametrize("confidence", [0.8, 0.9, 0.95, 0.99])
def test_paired_t_interval_equals_scipys_t_interval_of_the_differences(confidence):
    from scipy import stats

    rng = np.random.default_rng(4)
    a, b = rng.normal(1.0, 0.5, 9), rng.normal(0.8, 0.5, 9)
    d = a - b
    lo, hi = stats.t.interval(confidence, d.size - 1, loc=d.mean(), scale=stats.sem(d))
    r = paired_t_interval(a, b, confidence)
    assert r["n"] == 9 and r["mean"] == pytest.approx(d.mean(), abs=1e-15)
    assert (r["ci_lo"], r["ci_hi"]) == pytest.approx((lo, hi), rel=1e-12)
    assert r["excludes_zero"] == (lo > 0 or hi < 0)


def test_paired_t_interval_of_no_pair_and_of_one_pair():
    assert paired_t_interval([], [])["mean"] is None
    assert paired_t_interval([2.0], [0.5]) == {"mean": 1.5, "ci_lo": 1.5, "ci_hi": 1.5, "n": 1, "excludes_zero": False}
    with pytest.raises(DPPError, match="confidence"):
        paired_t_interval([1.0, 2.0], [0.0, 0.0], confidence=1.0)


def test_wilson_interval_equals_hand_computed_values():
    z = 1.959963984540054
    # 0 of n: (0, z² / (n + z²)); n of n: (n / (n + z²), 1)
    assert wilson_interval(0, 100) == pytest.approx((0.0, z * z / (100 + z * z)), abs=1e-15)
    assert wilson_interval(100, 100) == pytest.approx((100 / (100 + z * z), 1.0), abs=1e-15)
    # k of n: (k + z²/2 ± z √(k (n − k) / n + z²/4)) / (n + z²)
    for k, n in [(8, 16), (3, 40), (1, 1)]:
        half = z * math.sqrt(k * (n - k) / n + z * z / 4)
        expected = ((k + z * z / 2 - half) / (n + z * z), (k + z * z / 2 + half) / (n + z * z))
        assert wilson_interval(k, n) == pytest.approx(expected, abs=1e-12)
    assert wilson_interval(8, 16)[0] == pytest.approx(1 - wilson_interval(8, 16)[1], abs=1e-15)  # symmetric at 1/2
    with pytest.raises(DPPError, match="Wilson"):
        wilson_interval(1, 0)
