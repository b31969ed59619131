"""Temporal samplers: weights, exactness and the horizon/span promises the Uniface relies on."""
import math

import numpy as np
import pytest

from couplet.interface import temporal
from couplet.interface.errors import ConfigError, SamplingError

STAMPS = np.array([0.0, 0.5, 1.0, 1.5, 2.0, 2.5, 3.0])


def used(sampler, stamps, t):
    """{stamp: weight} of a fetch at t."""
    idx, w = sampler.weights(np.asarray(stamps, dtype=float), t)
    return {float(stamps[i]): float(x) for i, x in zip(idx, w)}


def test_mean_counts_each_frame_once():
    # MUI divides by one more than the number of frames averaged; here it is the plain mean
    assert used(temporal.Mean(lower=1.0), STAMPS, 2.0) == pytest.approx({1.0: 1 / 3, 1.5: 1 / 3, 2.0: 1 / 3})
    assert used(temporal.Mean(lower=0.5, upper=0.5), STAMPS, 1.5) == pytest.approx(
        {1.0: 1 / 3, 1.5: 1 / 3, 2.0: 1 / 3})
    assert used(temporal.Mean(), STAMPS, 2.5) == {2.5: 1.0}


def test_sum_sums():
    assert used(temporal.Sum(lower=1.0), STAMPS, 3.0) == {2.0: 1.0, 2.5: 1.0, 3.0: 1.0}
    with pytest.raises(SamplingError, match=r"no frame stamped in \[3.6, 3.9\]"):
        temporal.Sum(lower=0.3).weights(STAMPS, 3.9)


def test_linear_is_exact_for_data_linear_in_time_and_at_a_stamp():
    stamps = np.array([0.0, 0.3, 1.1, 1.2, 4.0])
    values = 2.0 - 3.5 * stamps
    s = temporal.Linear()
    for t in (0.0, 0.1, 0.3, 0.7, 1.15, 3.99, 4.0):
        idx, w = s.weights(stamps, t)
        assert len(idx) <= 2 and w.sum() == pytest.approx(1.0, abs=1e-15)
        assert w @ values[idx] == pytest.approx(2.0 - 3.5 * t, abs=1e-14)
    assert used(s, stamps, 1.1) == {1.1: 1.0}
    for t in (-0.1, 4.1):
        with pytest.raises(SamplingError, match="before and after"):
            s.weights(stamps, t)
    with pytest.raises(SamplingError, match="stamps in that window: none"):
        s.weights(np.array([]), 1.0)


def test_gauss_weights_normalised_with_sigma_as_standard_deviation():
    s = temporal.Gauss(sigma=0.5)
    w = used(s, STAMPS, 1.5)
    assert sum(w.values()) == pytest.approx(1.0, abs=1e-15)
    assert w[1.0] / w[1.5] == pytest.approx(math.exp(-0.5), rel=1e-14)   # one sigma away: exp(-1/2)
    assert w[0.5] / w[1.5] == pytest.approx(math.exp(-2.0), rel=1e-14)   # two sigma away: exp(-2)
    assert set(used(temporal.Gauss(sigma=0.4), STAMPS, 1.5)) == {0.5, 1.0, 1.5, 2.0, 2.5}  # cutoff 3 sigma
    assert set(used(temporal.Gauss(sigma=0.5, cutoff=0.6), STAMPS, 1.5)) == {1.0, 1.5, 2.0}


def test_gauss_far_frames_do_not_underflow_to_nan():
    w = used(temporal.Gauss(sigma=0.004, cutoff=1.0), STAMPS, 1.2)  # nearest frame 50 sigma away
    assert all(np.isfinite(list(w.values()))) and sum(w.values()) == pytest.approx(1.0)
    assert w[1.0] == pytest.approx(1.0)


def test_exact_picks_the_stamp_within_tol():
    s = temporal.Exact(tol=1e-6)
    assert used(s, STAMPS, 1.5 + 5e-7) == {1.5: 1.0}
    assert used(temporal.Exact(tol=0.3), STAMPS, 1.2) == {1.0: 1.0}     # the nearest one
    with pytest.raises(SamplingError, match=r"temporal Exact: no frame stamped in .* for t = 1.25"):
        s.weights(STAMPS, 1.25)


SAMPLERS = [temporal.Exact(), temporal.Exact(tol=0.1), temporal.Mean(lower=1.0), temporal.Mean(lower=0.5, upper=0.5),
            temporal.Sum(lower=0.5), temporal.Linear(), temporal.Gauss(sigma=0.3), temporal.Gauss(0.2, cutoff=0.4)]


@pytest.mark.parametrize("s", SAMPLERS, ids=repr)
@pytest.mark.parametrize("t", [0.5, 1.0, 1.5, 1.75, 2.0])
def test_span_contains_t_and_every_stamp_used(s, t):
    lo, hi = s.span(t)
    assert lo <= t <= hi
    try:
        picked = used(s, STAMPS, t)
    except SamplingError:
        return  # e.g. Exact between stamps
    assert all(lo - 1e-12 <= st <= hi + 1e-12 for st in picked)


@pytest.mark.parametrize("s", SAMPLERS, ids=repr)
@pytest.mark.parametrize("t", [0.5, 1.0, 1.5, 1.75, 2.0])
def test_answer_is_final_once_the_horizon_is_committed(s, t):
    """The Uniface answers as soon as the peer has committed some stamp c >= horizon(t), from the frames
    stamped in span(t) up to c: later commits must not change the answer."""
    lo, hi = s.span(t)
    h = s.horizon(t)
    full = STAMPS[(STAMPS >= lo - 1e-9) & (STAMPS <= hi + 1e-9)]
    try:
        want = used(s, full, t)
    except SamplingError:
        return
    for c in STAMPS[STAMPS >= h]:
        seen = full[full <= min(hi, c)]
        assert used(s, seen, t) == pytest.approx(want), (c, seen)


def test_from_config_and_bad_parameters():
    assert isinstance(temporal.from_config({"kind": "mean", "lower": 0.5}), temporal.Mean)
    assert set(temporal.TEMPORAL) == {"exact", "mean", "linear", "gauss", "sum", "hold", "extrapolate"}
    with pytest.raises(ConfigError, match="did you mean 'lower'"):
        temporal.from_config({"kind": "mean", "lowr": 0.5})
    with pytest.raises(ConfigError, match=r"u.temporal.tol: unknown parameter of Linear; 'linear' takes no parameters"):
        temporal.from_config({"kind": "linear", "tol": 1e-3}, "u.temporal")      # not object's *args, **kwargs
    with pytest.raises(ValueError, match="sigma must be > 0"):
        temporal.Gauss(0.0)
    with pytest.raises(ValueError, match=">= 0"):
        temporal.Mean(lower=-1.0)
    with pytest.raises(ValueError, match=">= 0"):
        temporal.Exact(tol=float("nan"))


def test_hold_and_extrapolate_against_the_formulas():
    # Hold: the latest stamp held; Extrapolate: v1 + (t - s1) / (s1 - s0) (v1 - v0) from the latest two,
    # exact for data linear in time; one frame, or t at the latest stamp: that frame alone
    stamps = np.array([0.0, 0.5, 1.0])
    values = 2.0 + 3.0 * stamps
    assert used(temporal.Hold(), stamps, 1.3) == {1.0: 1.0}
    for t in (1.0, 1.2, 1.5, 3.0):
        idx, w = temporal.Extrapolate().weights(stamps, t)
        assert float(w @ values[idx]) == pytest.approx(2.0 + 3.0 * t, rel=1e-14)
    assert used(temporal.Extrapolate(), stamps, 1.0) == {1.0: 1.0}
    assert used(temporal.Extrapolate(), stamps[:1], 0.7) == {0.0: 1.0}
    a = (1.2 - 1.0) / (1.0 - 0.5)
    assert used(temporal.Extrapolate(), stamps, 1.2) == {1.0: 1.0 + a, 0.5: -a}
    for sampler in (temporal.Hold(), temporal.Extrapolate()):
        assert sampler.lagged and sampler.span(2.0) == (-math.inf, 2.0) and sampler.horizon(2.0) == 2.0
        with pytest.raises(SamplingError, match="no frame"):
            sampler.weights(np.array([]), 1.0)
    assert isinstance(temporal.from_config({"kind": "extrapolate"}), temporal.Extrapolate)
    assert not temporal.Exact().lagged and not temporal.Linear().lagged
