"""Declared ports, the solvers' check hooks and the one Schedule: bad wiring fails at `couplet check`."""
from pathlib import Path
from types import SimpleNamespace

import pytest

from couplet.run.case import from_dict, load_case
from couplet.interface.errors import ConfigError
from couplet.solvers.common.ports import Port, check_ports, wire
from couplet.solvers.common.schedule import Schedule

PORTS = [Port("velocity", "send", "(u, v) at the cell centres", components=2),
         Port("wall_top", "receive", "(u, v) on the top wall", components=2, required=True),
         Port("wall_*", "receive", "(u, v) on another wall", components=2)]


def test_check_ports_accepts_names_and_patterns():
    check_ports("c.toml", "x", PORTS, ["velocity"], ["wall_top", "wall_left"])


@pytest.mark.parametrize("sends, receives, match", [
    (["velocity"], ["wall_top", "wal_left"], r"c.toml: F: unknown field 'wal_left' \(did you mean 'wall_top'\?\)"),
    (["velocty"], ["wall_top"], r"unknown field 'velocty' \(did you mean 'velocity'\?\).*no send port"),
    (["velocity", "wall_top"], ["wall_top"], r"wrong direction: the case says this domain sends 'wall_top'"),
    (["velocity"], ["velocity", "wall_top"], r"wrong direction: the case says this domain receives 'velocity'"),
    (["velocity"], [], r"missing required port 'wall_top'"),
])
def test_check_ports_names_the_field_and_lists_the_ports(sends, receives, match):
    with pytest.raises(ConfigError, match=match) as info:
        check_ports("c.toml", "x", PORTS, sends, receives, {"wal_left": "F"})
    assert "solver x has ports: send velocity" in str(info.value)


CAVITY = """
run = { t_end = 0.5, dt_comm = 0.05 }
[domains]
cavity = { solver = "fdm", params = { problem = "cavity", cavity = { n = 8, lid = 0.0, coupled = ["top"], dt = 0.025 } } }
peer = { solver = "peer.py" }
[interfaces.lid]
domains = ["cavity", "peer"]
dim = 2
[interfaces.lid.fields.velocity]
from = "cavity"
spatial = { kind = "exact" }
temporal = { kind = "exact" }
[interfaces.lid.fields.wall_top]
from = "peer"
spatial = { kind = "nearest", r = 1e-6 }
temporal = { kind = "exact" }
"""


def cavity_case(tmp_path, *change):
    (tmp_path / "peer.py").write_text("# a third-party peer\n")
    text = CAVITY
    for old, new in change:
        assert old in text
        text = text.replace(old, new)
    path = tmp_path / "case.toml"
    path.write_text(text)
    return path


def couplet_check(path, capsys):
    """`couplet check PATH` in-process (the command's main): (exit status, stdout, stderr)."""
    from couplet.cli import main

    status = main(["check", str(path)])
    out = capsys.readouterr()
    return SimpleNamespace(returncode=status, stdout=out.out, stderr=out.err)


def test_couplet_check_prints_ports_and_wiring(tmp_path, capsys):
    out = couplet_check(cavity_case(tmp_path), capsys)
    assert out.returncode == 0, out.stderr
    assert "domain cavity (fdm x1):\n  send velocity, 2 components: (u, v) at the cell centres" in out.stdout
    assert "receive wall_top, 2 components, required:" in out.stdout
    assert "domain peer (peer.py x1): ports not declared" in out.stdout
    assert ("interface lid: wall_top: peer [-] -> cavity [wall_top], spatial NearestNeighbor(r=1e-06)"
            in out.stdout)
    assert "interface lid: velocity: cavity [velocity] -> peer [-], spatial Exact" in out.stdout


@pytest.mark.parametrize("change, message", [
    (("fields.wall_top]", "fields.wall_tpo]"),
     "interfaces.lid.fields.wall_tpo: unknown field 'wall_tpo' (did you mean 'wall_top'?): this domain receives it,"
     " but no receive port of solver fdm takes it. solver fdm has ports: send velocity"),
    (('cavity = { n = 8, lid = 0.0, coupled = ["top"]', 'cavity = { n = 8, lid = 0.0, coupled = ["top", "left"]'),
     "domain 'cavity': missing required port 'wall_left': no interface field lets this domain receive it"),
    (('from = "peer"', 'from = "cavity"'),
     "interfaces.lid.fields.wall_top: wrong direction: the case says this domain sends 'wall_top', but 'wall_top'"
     " is a receive port of solver fdm"),
])
def test_couplet_check_refuses_bad_wiring_with_a_clear_message(tmp_path, capsys, change, message):
    out = couplet_check(cavity_case(tmp_path, change), capsys)
    assert out.returncode == 2 and out.stdout == ""
    assert message in out.stderr and str(tmp_path / "case.toml") in out.stderr


def test_a_misnamed_wall_field_no_longer_leaves_the_channel_uncoupled(tmp_path):
    """spectral/solver.py and fdm/channel.py took only fields named u_bottom / u_top and dropped any
    other silently: the domain then ran uncoupled. Now the field is refused at load."""
    (tmp_path / "plate.py").write_text("# a third-party peer\n")
    for solver, params in (("spectral", {"n": 8}), ("fdm", {"problem": "channel"})):
        raw = {"run": {"t_end": 0.05, "dt_comm": 0.01},
               "domains": {"channel": {"solver": solver, "params": params}, "plate": {"solver": "plate.py"}},
               "interfaces": {"wall": {"domains": ["channel", "plate"], "dim": 1, "fields": {
                   "u_tpo": {"from": "plate", "spatial": {"kind": "exact"}, "temporal": {"kind": "exact"}}}}}}
        with pytest.raises(ConfigError, match=r"w.toml: domain 'channel': interfaces.wall.fields.u_tpo: unknown"
                                              r" field 'u_tpo' \(did you mean 'u_top'\?\)"):
            from_dict(raw, "wall", "w.toml", case_dir=tmp_path)
        raw["interfaces"]["wall"]["fields"] = {
            "u_top": {"from": "plate", "spatial": {"kind": "exact"}, "temporal": {"kind": "exact"}}}
        assert from_dict(raw, "wall", "w.toml", case_dir=tmp_path).interfaces["wall"].fields["u_top"]


def test_the_cavity_takes_no_wall_field_for_a_side_it_does_not_couple(tmp_path):
    """A wall_<side> field for a side not in cavity.coupled used to be skipped."""
    with pytest.raises(ConfigError, match=r"fields.wall_top: unknown field 'wall_top'.*no receive port"):
        load_case(cavity_case(tmp_path, ('coupled = ["top"]', "coupled = []")))


def heat_case(tmp_path, old, new):
    text = (Path(__file__).parent.parent / "cases" / "heat-1d-split" / "case.toml").read_text()
    assert old in text
    path = tmp_path / "case.toml"
    path.write_text(text.replace(old, new))
    return path


@pytest.mark.parametrize("old, new, message", [
    ("fields.u_left]", "fields.u_lefft]", "interfaces.split.fields.u_lefft: unknown field 'u_lefft' (did you mean"
     " 'u_left'?): this domain sends it, but no send port of solver fdm takes it"),
    ("fields.u_right]", "fields.u_top]", "interfaces.split.fields.u_top: unknown field 'u_top'"),
    ('left_bc = "interface"', 'left_bc = "dirichlet"', "domain 'right': interfaces.split.fields.u_right: unknown"
     " field 'u_right': this domain sends it, but no send port of solver fdm takes it. solver fdm has ports:"
     " send u: u at the interior nodes"),     # a domain with no interface side sends only plain u
])
def test_heat_fields_name_the_side_they_feed(tmp_path, capsys, old, new, message):
    """The heat ports were the pattern u*, which took a misspelled u_lefft (or any u... name)."""
    out = couplet_check(heat_case(tmp_path, old, new), capsys)
    assert out.returncode == 2 and message in out.stderr, out.stderr


def test_a_heat_interface_side_nothing_feeds_fails_at_load(tmp_path):
    path = heat_case(tmp_path, "[interfaces.split.fields.u_right]\nfrom = \"right\"",
                     "[interfaces.split.fields.u]\nfrom = \"left\"")
    with pytest.raises(ConfigError, match=r"domains.left.params: the interface sides \['right'\] take their"
                                          r" values from a peer, but 0 interface field\(s\) feed this domain"):
        load_case(path)


def test_wire_refuses_a_field_no_port_takes_even_past_the_loader():
    uni = SimpleNamespace(name="wall")
    cfg = SimpleNamespace(source="plate")
    ctx = SimpleNamespace(domain="channel", unifaces={"wall": uni}, fields=lambda name: {"u_upper": cfg},
                          case=SimpleNamespace(file="w.toml", domains={"channel": SimpleNamespace(solver="spectral")}))
    ports = [Port("u", "send", "profile"), Port("u_top", "receive", "top wall")]
    with pytest.raises(ConfigError, match=r"w.toml: domain 'channel': interfaces.wall.fields.u_upper: unknown field"):
        wire(ctx, ports)
    ctx.fields = lambda name: {"u_top": cfg}
    (bound,) = wire(ctx, ports)["u_top"]
    assert bound.field == "u_top" and bound.uniface is uni and bound.port.name == "u_top"


@pytest.mark.parametrize("case, overrides, match", [
    ("heat-1d-split", ["domains.left.ranks=2"], r"domains.left.ranks: the heat1d FDM solver runs on 1 rank"),
    ("heat-1d-split", ["run.dt_comm=0.03"], r"run.dt_comm = 0.03 must divide run.t_end = 0.05"),
    ("heat-2d-split", ["run.dt_comm=0.01"], r"run.dt_comm: heat2d exchanges every step"),
    ("partitioned-heat", ["domains.dirichlet.params.time.dt=0.05"], r"time.dt = 0.05: one implicit Euler step"),
    ("partitioned-heat", ["domains.neumann.params.coupling.tolerance=1e-6"], r"coupling.tolerance: .* differs from domain"),
    ("robin-robin-poisson", ["domains.right.params.coupling.side=\"left\""], r"robin_right: wrong direction"),
    ("robin-robin-poisson", ["domains.right.params.coupling.role=\"schwarz\""], r"unknown field 'robin_right' \(did you mean 'u_right'\?\)"),
    ("sph-perturbation", ["run.dt_comm=1e-3"], r"run.dt_comm = 0.001 must be a whole number of time steps"),
    ("sph-perturbation", ['domains.fine.params.restart="x.h5"'], r"params.restart: checkpoints are implemented"),
    ("sph-perturbation", ['domains.fine.params.pressure_correction="normal"', "problem.kT=1e-4"],
     r"domains.fine.params.pressure_correction = 'normal' is implemented for deterministic 2D SPH"),
    ("sph-couette-transient-single", ["domains.sph.params.checkpoint_every=1e-4"],
     r"checkpoint_every = 0.0001 must be a whole number of steps dt = 7.8125e-05"),
    ("lj-fluid", ["run.t_equil=300.0"], r"run.t_end = 210.0 must exceed run.t_equil = 300.0"),
    ("dpd-equilibrium", ["run.t_end=0.01"], r"run.t_end = 0.01 is shorter than one step domains.dpd.params.dt"),
])
def test_what_a_solver_would_refuse_after_launch_fails_at_load(case, overrides, match):
    with pytest.raises(ConfigError, match=match):
        load_case(case, overrides)


@pytest.mark.parametrize("case, overrides, message", [
    # SPH: the constrained layer fetches between exchanges (was LayerConstraint's, after launch)
    ("sph-couette-transient", ['interfaces.hybrid.fields.state_coarse.temporal={kind="exact"}'],
     "interfaces.hybrid.fields.state_coarse.temporal: an SPH sub-domain fetches the other's data between"
     " exchanges, so the temporal sampler must be one of explicit coupling"),
    # FEM: the split of the mesh (was Split.make's, after launch)
    ("robin-robin-poisson", ["domains.left.params.coupling.split=0.33", "domains.right.params.coupling.split=0.33"],
     "domains.left.params.coupling: the right end of the left sub-domain, x = 0.33, is not on a mesh line"),
    ("robin-robin-poisson", ["domains.left.params.coupling.split=2.5", "domains.right.params.coupling.split=2.5"],
     "domains.left.params.coupling: the sub-domains [0, 2.5] and [2.5, 2] must lie inside [0, 2]"),
])
def test_couplet_check_refuses_what_the_programs_refused_after_launch(case, overrides, message, capsys):
    from couplet.cli import main

    argv = ["check", case] + [a for o in overrides for a in ("--set", o)]
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert message in err and f"cases/{case}/case.toml" in err, err


def test_channel_checks_at_load():
    base = {"run": {"t_end": 0.05}, "domains": {"c": {"solver": "fdm", "params": {"problem": "channel",
                                                                                    "channel": {"ny": 16}}}}}
    with pytest.raises(ConfigError, match=r"domains.c.params.channel.dt = 0.003 must divide run.t_end = 0.05"):
        from_dict({**base, "domains": {"c": {"solver": "fdm", "params": {"problem": "channel", "channel": {
            "ny": 16, "dt": 0.003}}}}}, "c", "c.toml")
    with pytest.raises(ConfigError, match=r"domains.c.ranks: the spectral solver runs on 1 rank"):
        from_dict({**base, "domains": {"c": {"solver": "spectral", "ranks": 2}}}, "c", "c.toml")
    with pytest.raises(ConfigError, match=r"run.dt_comm = 0.01 must be a whole number of time steps dt = 0.015"):
        from_dict({"run": {"t_end": 0.03, "dt_comm": 0.01}, "domains": {"c": {"solver": "spectral",
                                                                               "params": {"dt": 0.015}}}}, "c", "c.toml")


def test_schedule_fits():
    # window: dt shrinks to divide dt_comm; without one, t_end
    s = Schedule.make(0.05, 3e-4, 0.01, fit="window")
    assert (s.per_exchange, s.steps, s.dt) == (34, 170, 0.01 / 34) and s.windowed
    s = Schedule.make(0.05, 3e-4, fit="window")
    assert (s.per_exchange, s.steps, s.dt) == (1, 167, 0.05 / 167) and not s.windowed
    # end: dt shrinks to divide t_end; dt_comm must be whole steps of that dt
    s = Schedule.make(0.05, 0.0025, 0.01, fit="end")
    assert (s.per_exchange, s.steps, s.dt) == (4, 20, 0.05 / 20)
    # given: dt kept, and it must divide
    s = Schedule.make(0.25, 6.25e-4, 1.25e-3, fit="given", rtol=1e-6)
    assert (s.per_exchange, s.steps, s.dt) == (2, 400, 6.25e-4)
    assert [k for k in range(1, 9) if s.exchange_after(k)] == [2, 4, 6, 8]
    # nearest: t_end rounded to a step; at_least: the first step at or after t_end
    assert Schedule.make(1.0, 0.3, fit="nearest").steps == 3
    assert Schedule.make(1.0, 0.3, fit="at_least").steps == 4


@pytest.mark.parametrize("args, match", [
    ((0.05, 1e-3, 0.03, "window"), r"f.toml: run.dt_comm = 0.03 must divide run.t_end = 0.05"),
    ((0.05, 0.003, None, "given"), r"f.toml: P.dt = 0.003 must divide run.t_end = 0.05"),
    ((0.048, 0.004, 0.01, "given"), r"run.dt_comm = 0.01 must be a whole number of time steps dt = 0.004 \(P.dt\)"),
    ((0.05, 0.004, 0.01, "end"), r"dt = 0.00384615 \(from P.dt, shrunk to divide run.t_end\)"),
    ((0.05, 0.02, 0.05, "given"), r"P.dt = 0.02 must divide"),
    ((0.01, 0.04, None, "nearest"), r"run.t_end = 0.01 is shorter than one step P.dt = 0.04"),
])
def test_schedule_errors_name_the_keys(args, match):
    t_end, dt, dt_comm, fit = args
    with pytest.raises(ConfigError, match=match):
        Schedule.make(t_end, dt, dt_comm, fit=fit, where="f.toml", dt_key="P.dt")
