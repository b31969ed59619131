"""The adaptive communication interval (couplet.interface.adaptive, run.dt_comm_tol)."""
import math

import numpy as np
import pytest

from couplet.interface.adaptive import IntervalController
from couplet.interface.errors import ConfigError
from couplet.run.case import load_case
from couplet.run.launch import run_case


def test_on_quadratic_data_the_estimate_is_the_linear_extrapolation_error_and_meets_tol():
    u = lambda t: np.array([3.0 * t * t - t + 2.0, -0.5 * t * t])     # noqa: E731 -- two "nodes"
    ctl = IntervalController(tol=1e-6, h_min=1e-4, h_max=1.0)
    assert ctl.next(0.0, u(0.0)) == 1e-4 and ctl.next(1e-4, u(1e-4)) == 1e-4   # fewer than three states
    t0, t1, t2 = 0.0, 1e-4, 2e-4
    h = ctl.next(t2, u(t2))
    line = u(t2) + (u(t2) - u(t1)) / (t2 - t1) * h                  # what the peer extrapolates at t2 + h
    true = float(np.max(np.abs(u(t2 + h) - line)))
    assert ctl.estimate(h) == pytest.approx(true, rel=1e-6)
    assert h == pytest.approx(2e-4)                                  # grows at most 2x per interval
    for _ in range(30):                                              # then settles where the error is tol
        t0, t1, t2 = t1, t2, t2 + h
        h = ctl.next(t2, u(t2))
    assert ctl.estimate(h) == pytest.approx(1e-6, rel=1e-6) and 1e-4 < h < 1.0
    assert h == pytest.approx(0.5 * (-(t2 - t1) + math.sqrt((t2 - t1) ** 2 + 4e-6 / 3.0)), rel=1e-9)


def test_bounds_hold_and_straight_data_take_the_largest_interval():
    ctl = IntervalController(tol=1e-3, h_min=0.01, h_max=0.05)
    hs = [ctl.next(t, [2.0 * t]) for t in (0.0, 0.01, 0.02, 0.04, 0.08, 0.13)]
    assert hs == [0.01, 0.01, 0.02, 0.04, 0.05, 0.05]
    ctl = IntervalController(tol=1e-12, h_min=0.01, h_max=0.05)
    assert [ctl.next(t, [t * t * 100]) for t in (0.0, 0.01, 0.02)][-1] == 0.01
    with pytest.raises(ValueError, match="must follow the last exchange"):
        ctl.next(0.02, [0.0])
    with pytest.raises(ValueError, match=r"0 < h_min <= h_max"):
        IntervalController(1e-3, 0.1, 0.01)


def test_the_case_keys_are_checked_at_load():
    with pytest.raises(ConfigError, match=r"fields\.u_right\.temporal: run\.dt_comm_tol .* \"extrapolate\""):
        load_case("heat-1d-schwarz-overlap", ["run.dt_comm_tol=1e-4"])
    with pytest.raises(ConfigError, match=r"run\.dt_comm_tol: must be > 0 with run\.dt_comm"):
        load_case("heat-1d-split", ["run.dt_comm_tol=1e-4"])
    with pytest.raises(ConfigError, match=r"run\.dt_comm_tol: domain 'fine' \(sph\) has no adaptive"):
        load_case("sph-couette-transient", ["run.dt_comm_tol=1e-4"])


EXTRAPOLATE = [f'interfaces.overlap.fields.u_{s}.temporal={{kind = "extrapolate"}}' for s in ("left", "right")]


@pytest.mark.mpi
def test_an_adaptive_interval_exchanges_less_than_every_step_within_its_bounds(tmp_path):
    short = EXTRAPOLATE + ["run.t_end=0.01", "run.dt_comm=0.0025", "run.dt_comm_tol=1e-3"]
    s = run_case("heat-1d-schwarz-overlap", out=tmp_path, quiet=True, overrides=short)
    assert s["status"] == "ok", s["error"]
    steps = s["domains"]["left"]["steps"]
    assert 4 < s["metrics"]["exchanges"] < steps / 2          # bounds: 4 (dt_comm) .. steps (one step)
    assert s["metrics"]["l2_error_vs_analytic"] < 3e-3
    assert s["audits"]["overlap"]["heat"]["intervals"] == 4    # audited per run.dt_comm, paired
