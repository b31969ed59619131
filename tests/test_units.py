"""Units matched once in the case file (solvers/common/units.py): the conversion by quantity, a
program run in its own units giving the case-unit answer, the refusals, and `couplet check`'s print."""
import subprocess
import sys
import threading

import numpy as np
import pytest

from couplet.interface import Hub, create_unifaces
from couplet.interface.errors import ConfigError
from couplet.run.case import from_dict
from couplet.run.twin import context
from couplet.solvers.common.analytic import startup_channel
from couplet.solvers.common.params import Where, parse
from couplet.solvers.common.ports import Port
from couplet.solvers.common.units import QUANTITIES, Units
from couplet.solvers.spectral.channel import ChebyshevChannel


def test_factors_follow_the_dimensions():
    u = Units(length=2.0, time=5.0, mass=3.0)
    assert u.velocity == pytest.approx(0.4)
    assert u.factor("velocity") == pytest.approx(2.0 / 5.0)
    assert u.factor("stress") == pytest.approx(3.0 / (2.0 * 25.0))        # M L^-1 T^-2
    assert u.factor("kinematic_viscosity") == pytest.approx(4.0 / 5.0)
    assert u.factor("dynamic_viscosity") == pytest.approx(3.0 / 10.0)
    assert u.factor("count") == 1.0
    # eta = rho nu in every unit system: the factors multiply as the quantities do
    assert u.factor("dynamic_viscosity") == pytest.approx(u.factor("mass_density") * u.factor("kinematic_viscosity"))
    assert u.factor("stress") == pytest.approx(u.factor("dynamic_viscosity") / u.factor("time"))
    assert set(QUANTITIES) >= {"velocity", "stress", "length", "count"}


def test_time_from_velocity_and_the_refusals():
    u = parse(Units, {"length": 3.0, "velocity": 0.5}, Where("c.toml", "domains.md.units"))
    assert u.time == pytest.approx(6.0)
    with pytest.raises(ConfigError, match=r"domains.md.units.velocity: give time or velocity"):
        parse(Units, {"length": 3.0, "velocity": 0.5, "time": 1.0}, Where("c.toml", "domains.md.units"))
    with pytest.raises(ConfigError, match=r"domains.md.units.length: must be > 0"):
        parse(Units, {"length": 0.0}, Where("c.toml", "domains.md.units"))
    with pytest.raises(ValueError, match="unknown quantity 'speed'"):
        Port("u", "send", "u", quantity="speed")
    with pytest.raises(ValueError, match="2 quantities for 3 components"):       # more is a wider field's
        Port("u", "send", "u", components=3, quantity=("velocity", "count"))


OWN = {"length": 2.0, "time": 5.0, "mass": 3.0, "origin": [3.0]}


def wall_case(tmp_path, units):
    """A spectral channel driven by a scripted plate (case units) through its top wall: in case units
    the channel is [0, 1] (in its own: origin 3, length 2, so [0, 0.5]) with nu = 1 (own: 1 * 5 / 4)."""
    L, nu = (0.5, 1.25) if units else (1.0, 1.0)
    raw = {"run": {"t_end": 0.05, "dt_comm": 0.01, "timeout": 20.0},
           "domains": {"channel": {"solver": "spectral", "params": {"n": 24, "u_top": 0.0, "L": L, "nu": nu}},
                       "plate": {"solver": "plate.py"}},
           "interfaces": {"wall": {"domains": ["channel", "plate"], "dim": 1, "fields": {
               "u_top": {"from": "plate", "spatial": {"kind": "nearest", "r": 1e-6}, "temporal": {"kind": "exact"}},
               "u": {"from": "channel", "spatial": {"kind": "exact"}, "temporal": {"kind": "exact"}}}}}}
    if units:
        raw["domains"]["channel"]["units"] = dict(OWN)
    (tmp_path / "plate.py").write_text("# stands for the scripted peer of the test\n")
    return from_dict(raw, "wall", "w.toml", case_dir=tmp_path)


def run_wall(tmp_path, units):
    case = wall_case(tmp_path, units)
    top = 4.0 if units else 1.0                      # the moving wall in case coordinates
    hub, seen = Hub(), {}

    def plate():
        uni = create_unifaces("plate", ["wall"], 1, 20.0, hub=hub)["wall"]
        for k in range(6):
            uni.push("u_top", [[top]], [1.0])       # U = 1 in case units from t = 0
            uni.commit(0.01 * k)
        seen["points"] = uni.fetch_points("u", 0.05)[:, 0]
        seen["profile"] = uni.fetch_values("u", 0.05)
        uni.close()

    thread = threading.Thread(target=plate, daemon=True)
    thread.start()
    unifaces = create_unifaces("channel", ["wall"], 1, 20.0, hub=hub)
    (tmp_path / "channel").mkdir()
    ctx = context(case, "channel", tmp_path / "channel", unifaces)
    from couplet.solvers.spectral.solver import run

    run(ctx)
    unifaces["wall"].close()
    thread.join(10)
    return ctx, seen


@pytest.mark.parametrize("units", [False, True])
def test_a_program_in_its_own_units_gives_the_case_unit_answer(tmp_path, units):
    """Start-up Couette, U = nu = L = 1 in case units at t = 0.05: the channel in units of length 2,
    time 5, mass 3 and origin 3 sees t_end = 0.01, U = 2.5 and returns the same case-unit profile."""
    ctx, seen = run_wall(tmp_path, units)
    assert ctx.run.t_end == pytest.approx(0.01 if units else 0.05)
    y = seen["points"] - (3.0 if units else 0.0)       # case coordinates of the nodes, from the wall at rest
    assert y.min() == pytest.approx(0.0, abs=1e-12) and y.max() == pytest.approx(1.0)
    assert np.allclose(y, ChebyshevChannel(24, 1.0, 1.0, 0.01).y + 0.0, atol=1e-12)
    assert np.allclose(seen["profile"], startup_channel(y, 0.05), atol=1e-10)


def test_only_programs_that_support_units_may_have_them(tmp_path):
    base = {"run": {"t_end": 1.0, "dt_comm": 0.1}}
    sph = {**base, "domains": {"s": {"solver": "sph", "units": {"length": 2.0}}}}
    with pytest.raises(ConfigError, match=r"domains.s.units: solver 'sph' does not support units"):
        from_dict(sph, "x", "x.toml")
    (tmp_path / "prog.py").write_text("# a third-party program\n")
    script = {**base, "domains": {"p": {"solver": "prog.py", "units": {"time": 2.0}}}}
    with pytest.raises(ConfigError, match=r"domains.p.units: solver 'prog.py' does not support units"):
        from_dict(script, "x", "x.toml", case_dir=tmp_path)
    # the heat problem's ports carry a temperature-like u with no mechanical quantity: refused
    heat = {**base, "domains": {"a": {"solver": "fdm", "units": {"length": 2.0}, "params": {"right_bc": "interface"}},
                                "b": {"solver": "fdm", "params": {"left_bc": "interface"}}},
            "interfaces": {"i": {"domains": ["a", "b"], "dim": 1, "fields": {
                "u_left": {"from": "a", "spatial": {"kind": "nearest", "r": 0.1}, "temporal": {"kind": "exact"}},
                "u_right": {"from": "b", "spatial": {"kind": "nearest", "r": 0.1}, "temporal": {"kind": "exact"}}}}}}
    with pytest.raises(ConfigError, match=r"domains.a.units: port 'u' of solver 'fdm' declares no quantity"):
        from_dict(heat, "x", "x.toml")
    # a viscosity the solver already has must not be contradicted
    nu = {**base, "domains": {"c": {"solver": "spectral", "params": {"nu": 1.0}, "units": {"nu": 2.0}}}}
    with pytest.raises(ConfigError, match=r"domains.c.units.nu = 2: the solver's own viscosity is 1"):
        from_dict(nu, "x", "x.toml")
    # the identity is accepted everywhere (only nu, as a note for couplet check)
    ok = {**base, "domains": {"s": {"solver": "sph", "units": {"length": 1.0}}}}
    assert from_dict(ok, "x", "x.toml").domains["s"].units.identity


def test_the_check_hook_sees_the_run_in_the_domains_own_time():
    """dt = 0.005 fits dt_comm = 0.01 in case units; in a time unit of 5 the exchange is 0.002 < dt:
    the spectral check refuses it, naming the key."""
    raw = {"run": {"t_end": 0.05, "dt_comm": 0.01},
           "domains": {"c": {"solver": "spectral", "params": {"dt": 0.005}}}}
    assert from_dict(raw, "x", "x.toml").domains["c"].units.identity
    raw["domains"]["c"]["units"] = {"time": 5.0}
    with pytest.raises(ConfigError, match="dt_comm"):
        from_dict(raw, "x", "x.toml")


def test_couplet_check_prints_the_mapping_viscosity_and_re(tmp_path):
    (tmp_path / "case.toml").write_text("""
run = { t_end = 1.0 }
reference = { length = 1.0, velocity = 2.0 }
[domains]
c = { solver = "spectral", params = { nu = 1.25 }, units = { length = 2.0, time = 5.0, mass = 3.0 } }
d = { solver = "dpd", units = { nu = 0.292 } }
""")
    out = subprocess.run([sys.executable, "-m", "couplet.cli", "check", str(tmp_path / "case.toml")],
                         capture_output=True, text=True)
    assert out.returncode == 0, out.stderr
    assert "units c: 1 length = 2, 1 time = 5, 1 velocity = 0.4, 1 mass = 3 case units" in out.stdout
    assert "nu = 1.25 own (params) = 1 case; Re = 2" in out.stdout       # 1.25 * 2^2 / 5 = 1
    assert "units d: case units; nu = 0.292 own (units.nu) = 0.292 case; Re = 6.84932" in out.stdout
    assert "rho = 3 own = 3 case" in out.stdout


def test_scaled_uniface_converts_points_stamps_and_each_component():
    """A domain of length 2, time 5, mass 3, origin 1 pushes [u, tau, count] at its point 0.5, stamp 2:
    the case sees the point 2, stamp 10, [u 0.4, tau 3 / 50, count]; fetching back returns its own values.
    A field with fewer columns than the port's quantities takes the first ones."""
    from couplet.interface.spatial import Exact as ExactSampler
    from couplet.interface.temporal import Exact as ExactTime
    from couplet.solvers.common.units import ScaledUniface

    hub, raw = Hub(), {}
    opener = threading.Thread(target=lambda: raw.update(own=create_unifaces("own", ["i"], 1, 5.0, hub=hub)["i"]))
    opener.start()
    case_side = create_unifaces("case", ["i"], 1, 5.0, hub=hub)["i"]
    opener.join(5.0)
    units = Units(length=2.0, time=5.0, mass=3.0, origin=[1.0])
    own = ScaledUniface(raw["own"], units, {"m": ("velocity", "stress", "count"), "u": ("velocity", "stress", "count")})
    own.push("m", [[0.5]], [[1.0, 1.0, 7.0]])
    own.push("u", [[0.5]], [1.0])
    own.commit(2.0)
    assert case_side.fetch_points("m", 10.0)[0, 0] == pytest.approx(2.0)
    assert np.allclose(case_side.fetch_values("m", 10.0), [[0.4, 3.0 / 50.0, 7.0]])
    assert np.allclose(case_side.fetch_values("u", 10.0), [0.4])
    case_side.push("m", [[2.0]], [[0.4, 0.06, 7.0]])
    case_side.commit(10.0)
    got = own.fetch("m", [[0.5]], 2.0, ExactSampler(), ExactTime())
    assert np.allclose(got, [[1.0, 1.0, 7.0]])
    assert np.allclose(own.fetch_points("m", 2.0), [[0.5]])
    with pytest.raises(ConfigError, match="field 'x' has no declared quantity"):
        own.push("x", [[0.5]], [1.0])
    for u in (raw["own"], case_side):
        u.close()
