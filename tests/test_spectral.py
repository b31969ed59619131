"""Chebyshev channel solver: exponential convergence against the start-up Couette series, and the program."""

import numpy as np
import pytest

from couplet.run.case import from_dict
from couplet.run.twin import peer_case, run_beside_peer, run_inprocess
from couplet.solvers.common.analytic import startup_channel
from couplet.solvers.spectral.channel import ChebyshevChannel
from couplet.solvers.spectral.cheb import cheb, interpolate


def test_cheb_differentiates_and_interpolates_polynomials_exactly():
    D, x = cheb(8)
    assert np.allclose(D @ x**5, 5 * x**4, atol=1e-12)
    q = np.linspace(-1, 1, 13)
    assert np.allclose(interpolate(x**7 - x, x, q), q**7 - q, atol=1e-13)
    assert interpolate(x**2, x, x[3:4])[0] == x[3] ** 2          # exactly at a node


def test_couette_series_reference_value():
    assert startup_channel(0.9, 0.01) == pytest.approx(0.47950, abs=5e-6)
    assert np.allclose(startup_channel(np.array([0.0, 0.3, 1.0]), 50.0), [0.0, 0.3, 1.0], atol=1e-14)


def couette_error(n):
    ch = ChebyshevChannel(n, 1.0, 1.0, 0.01, "exp")
    u = ch.step(np.zeros(n + 1), (0.0, 1.0), 0.0)
    return abs(ch.at(u, 0.9)[0] - startup_channel(0.9, 0.01)), ch.at(u, 0.9)[0]


def test_exponential_convergence_on_start_up_couette():
    ns = (8, 12, 16, 20, 24)
    errs = [couette_error(n)[0] for n in ns]
    ratios = [a / b for a, b in zip(errs[:-1], errs[1:])]
    assert all(r > 10 for r in ratios)                # every +4 points gains more than a digit
    assert ratios[-1] > ratios[0]                     # and faster and faster: not algebraic
    assert errs[0] / errs[-1] > 1e6                   # an algebraic rate would need order > 12
    assert errs[-1] < 1e-9
    assert couette_error(32)[1] == pytest.approx(0.47950, abs=5e-6)


def test_poiseuille_with_moving_walls_exact_in_time_and_crank_nicolson_order_2():
    ch = ChebyshevChannel(16, 2.0, 0.5, 0.05, "exp")
    u = np.zeros(17)
    for _ in range(10):
        u = ch.step(u, (0.3, -0.2), 1.0)
    assert np.max(np.abs(u - startup_channel(ch.y, 0.5, 2.0, 0.5, 0.3, -0.2, 1.0))) < 1e-11
    errs = []
    for dt in (0.02, 0.01, 0.005):
        ch = ChebyshevChannel(16, 2.0, 0.5, dt, "cn")
        u = np.zeros(17)
        for _ in range(round(0.5 / dt)):
            u = ch.step(u, (0.0, 0.0), 1.0)
        errs.append(np.max(np.abs(u - startup_channel(ch.y, 0.5, 2.0, 0.5, 0, 0, 1.0))))
    assert np.log2(errs[1] / errs[2]) == pytest.approx(2.0, abs=0.1)


CASE = {"run": {"t_end": 0.01, "dt_comm": 0.01},
        "domains": {"channel": {"solver": "spectral", "params": {"n": 24, "probe": 0.9}}}}


def test_spectral_program_in_process(tmp_path):
    m = run_inprocess(from_dict(CASE, "couette", "c.toml"), tmp_path)["channel"]
    assert m["u_probe"] == pytest.approx(0.47950, abs=5e-6)
    assert m["max_error_vs_analytic"] < 1e-9


def test_wall_velocity_from_a_peer(tmp_path):
    """A scripted peer moves the top wall (u_top = 1 from t = 0): the result is start-up Couette."""
    solver = {"solver": "spectral", "params": {"n": 24, "u_top": 0.0}}
    case = peer_case(tmp_path, {"t_end": 0.05, "dt_comm": 0.01, "timeout": 20.0}, "channel", solver, "plate", "wall",
                     1, "u_top", "u")
    from couplet.solvers.spectral.solver import run

    m, seen = run_beside_peer(case, "channel", tmp_path / "channel", run, "plate", {"u_top": ([[1.0]], [1.0])},
                              [0.01 * k for k in range(6)], {"u": 0.05})
    assert "max_error_vs_analytic" not in m           # coupled wall: no analytic check inside
    ch = ChebyshevChannel(24, 1.0, 1.0, 0.01)
    assert np.allclose(seen["u"], startup_channel(ch.y, 0.05), atol=1e-10)
