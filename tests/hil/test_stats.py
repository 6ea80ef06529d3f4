"""The sweep statistics: Student's t quantiles against published table values, the Wilson interval, and a sample's
description; the t interval covers the true mean 95 % of the time where a normal-quantile interval would not."""

from __future__ import annotations

import math

import numpy as np
import pytest

from hil.report.stats import describe, t_cdf, t_quantile, wilson_interval

# t_{0.975, df} and t_{0.995, df} (two-sided 95 % and 99 %), to 9 decimals.
T975 = {1: 12.706204736, 2: 4.302652730, 3: 3.182446305, 5: 2.570581836, 10: 2.228138852, 19: 2.093024054,
        30: 2.042272456, 100: 1.983971519}
T995 = {1: 63.656741163, 3: 5.840909310, 19: 2.860934606}


@pytest.mark.parametrize(("df", "value"), sorted(T975.items()))
def test_t_quantile_matches_the_table_at_97_5_percent(df: int, value: float) -> None:
    assert t_quantile(0.975, df) == pytest.approx(value, abs=2e-9)
    assert t_quantile(0.025, df) == pytest.approx(-value, abs=2e-9)


@pytest.mark.parametrize(("df", "value"), sorted(T995.items()))
def test_t_quantile_matches_the_table_at_99_5_percent(df: int, value: float) -> None:
    assert t_quantile(0.995, df) == pytest.approx(value, rel=1e-9)


def test_t_cdf_is_symmetric_and_inverts_the_quantile() -> None:
    assert t_cdf(0.0, 4) == pytest.approx(0.5, abs=1e-15)
    for df in (1, 2.5, 7, 40):
        for p in (0.6, 0.9, 0.99):
            t = t_quantile(p, df)
            assert t_cdf(t, df) == pytest.approx(p, abs=1e-11)
            assert t_cdf(-t, df) == pytest.approx(1 - p, abs=1e-11)


def test_t_functions_refuse_what_has_no_answer() -> None:
    for bad in ((0.0, 3), (1.0, 3), (0.5, 0)):
        with pytest.raises(ValueError):
            t_quantile(*bad)


def test_wilson_interval_values_and_edges() -> None:
    lo, hi = wilson_interval(5, 20)
    assert (lo, hi) == (pytest.approx(0.1118617, abs=1e-6), pytest.approx(0.4687009, abs=1e-6))
    assert wilson_interval(0, 20) == (0.0, pytest.approx(0.1611252, abs=1e-6))
    assert wilson_interval(20, 20) == (pytest.approx(0.8388748, abs=1e-6), 1.0)
    assert wilson_interval(1, 1)[1] == 1.0 and wilson_interval(0, 1)[0] == 0.0
    for bad in ((3, 2), (-1, 4), (0, 0)):
        with pytest.raises(ValueError):
            wilson_interval(*bad)


def test_describe_leaves_out_and_counts_missing_values() -> None:
    data = [0.1, 0.4, None, 0.2, float("nan"), 0.3]
    d = describe(data)
    clean = np.array([0.1, 0.4, 0.2, 0.3])
    assert d["n"] == 4 and d["missing"] == 2
    assert d["mean"] == pytest.approx(clean.mean()) and d["std"] == pytest.approx(clean.std(ddof=1))
    half = T975[3] * clean.std(ddof=1) / 2.0
    assert d["ci"] == [pytest.approx(clean.mean() - half), pytest.approx(clean.mean() + half)]
    assert d["p50"] == pytest.approx(0.25) and d["p5"] == pytest.approx(np.percentile(clean, 5))
    assert d["min"] == 0.1 and d["max"] == 0.4
    one = describe([2.0])
    assert one["mean"] == 2.0 and one["std"] is None and one["ci"] is None
    assert describe([None])["mean"] is None and describe([])["n"] == 0


def test_the_t_interval_covers_the_mean_95_percent_of_the_time_for_five_samples() -> None:
    rng = np.random.default_rng(7)
    samples = rng.normal(3.0, 0.5, size=(4000, 5))
    covered = sum(1 for s in samples if describe(list(s))["ci"][0] <= 3.0 <= describe(list(s))["ci"][1])
    assert 0.935 <= covered / len(samples) <= 0.965
    # With the normal quantile instead of t's, five samples give about 88 %: the t quantile is what makes it 95 %.
    z_half = 1.959964 * samples.std(axis=1, ddof=1) / math.sqrt(5)
    z_cover = np.mean(np.abs(samples.mean(axis=1) - 3.0) <= z_half)
    assert z_cover < 0.91
