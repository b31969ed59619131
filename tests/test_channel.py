"""FDM start-up channel flow (Couette + Poiseuille) against the analytic series: second order in space."""
import numpy as np
import pytest

from couplet.run.case import from_dict, load_case
from couplet.interface.errors import ConfigError
from couplet.solvers.common.analytic import startup_channel
from couplet.solvers.fdm.channel import Channel1D
from couplet.run.twin import run_inprocess


def test_series_matches_the_reference_value():
    assert startup_channel(0.9, 0.01) == pytest.approx(0.47950, abs=5e-6)


@pytest.mark.parametrize("scheme, dt_of_h", [("cn", lambda h: 2e-4), ("implicit", lambda h: 0.5 * h * h),
                                             ("explicit", lambda h: 0.4 * h * h)])
def test_second_order_in_space_on_three_grids(scheme, dt_of_h):
    errs = []
    for ny in (8, 16, 32):
        steps = round(0.1 / dt_of_h(1 / ny))
        ch = Channel1D(ny, 1.0, 1.0, 0.1 / steps, scheme)
        u = np.zeros(ny + 1)
        u[-1] = 1.0                                  # the plate moves from t = 0
        for _ in range(steps):
            u = ch.step(u, (0.0, 1.0), 0.5)          # moving top wall and a pressure gradient
        errs.append(np.max(np.abs(u - startup_channel(ch.y, 0.1, 1, 1, 0, 1, 0.5))))
    order = np.log2(errs[1] / errs[2])
    assert order == pytest.approx(2.0, abs=0.15)


def test_explicit_step_beyond_stability_is_refused():
    with pytest.raises(ValueError, match="unstable"):
        Channel1D(32, 1.0, 1.0, 1e-3, "explicit")


CASE = {"run": {"t_end": 0.05, "dt_comm": 0.01},
        "domains": {"channel": {"solver": "fdm", "params": {"problem": "channel", "channel": {
            "ny": 64, "scheme": "cn", "dt": 1e-4, "probe": 0.9, "forcing": 0.0}}}}}


def test_channel_program_in_process(tmp_path):
    m = run_inprocess(from_dict(CASE, "couette-fdm", "c.toml"), tmp_path)["channel"]
    assert m["max_error_vs_analytic"] < 2e-4
    assert m["u_probe"] == pytest.approx(startup_channel(0.9, 0.05), abs=2e-4)


def test_channel_config_errors_name_the_key():
    with pytest.raises(ConfigError, match=r"params.channel.scheme: expected one of"):
        from_dict({**CASE, "domains": {"channel": {"solver": "fdm", "params": {
            "problem": "channel", "channel": {"scheme": "rk4"}}}}}, "x", "c.toml")
    with pytest.raises(ConfigError, match=r"params.problem: expected one of \['heat1d', 'heat2d', 'channel', 'cavity'\]"):
        load_case("heat-1d-split", ['domains.left.params.problem="chanel"'])
