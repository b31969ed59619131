"""Multi-domain channel cases against the case's [reference.profile] (solvers/common/reference.py):
the profile metric in a domain's own units, the refusals, and the two-layer DPD | FDM Couette."""
import json
from types import SimpleNamespace

import numpy as np
import pytest
from case_runs import couplet_run

from couplet.interface.errors import ConfigError
from couplet.run.case import from_dict, load_case
from couplet.solvers.common.params import Where
from couplet.solvers.common.reference import Reference, parse_reference, profile_metrics
from couplet.solvers.common.units import Units

PROFILE = {"velocity": 2.0, "profile": {"h": [2.0, 4.0], "eta": [1.0, 0.5], "u_top": 2.0,
                                        "owned": {"low": [0.0, 2.0]}}}


def fake_ctx(domain, units):
    return SimpleNamespace(case=SimpleNamespace(reference=parse_reference(PROFILE, Where("x"))),
                           units=units, domain=domain)


def test_profile_metric_in_a_domains_own_units():
    """tau = 2 / (2/1 + 4/0.5) = 0.2: u = 0.2 y below y = 2, 0.4 + 0.4 (y - 2) above. A domain of length
    unit 2 and velocity unit 0.5 (origin 0) sees u_own = u / 0.5 at y_own = y / 2."""
    units = Units(length=2.0, velocity=0.5)
    y_case = np.linspace(0.0, 6.0, 13)
    exact = np.where(y_case <= 2.0, 0.2 * y_case, 0.4 + 0.4 * (y_case - 2.0))
    profiles = [exact / 0.5 + 1.0, exact / 0.5, exact / 0.5]          # a transient, then two steady intervals
    m = profile_metrics(fake_ctx("high", units), y_case / 2.0, [1.0, 2.0, 3.0], profiles)
    assert m["max_profile_error"] == pytest.approx(0.0, abs=1e-12)     # the last quarter (one interval) only
    off = [p + 0.1 for p in profiles]                                   # 0.1 own = 0.05 case = 2.5 % of U
    assert profile_metrics(fake_ctx("high", units), y_case / 2.0, [1, 2, 3], off)["profile_error_high"] == \
        pytest.approx(0.025)
    # "low" owns [0, 2] only: an error above y = 2 does not count there
    bad = [np.where(y_case > 2.0, p + 10.0, p) for p in profiles]
    assert profile_metrics(fake_ctx("low", units), y_case / 2.0, [1, 2, 3], bad)["max_profile_error"] == \
        pytest.approx(0.0, abs=1e-12)
    assert profile_metrics(SimpleNamespace(case=SimpleNamespace(reference=Reference()), units=units, domain="x"),
                           y_case, [1.0], [exact]) == {}


def test_reference_refusals():
    base = {"run": {"t_end": 1.0}, "domains": {"c": {"solver": "spectral"}}}
    with pytest.raises(ConfigError, match=r"reference.profile.owned.fdm: unknown domain"):
        from_dict({**base, "reference": {"profile": {"h": [1.0], "eta": [1.0], "owned": {"fdm": [0.0, 1.0]}}}},
                  "x", "x.toml")
    with pytest.raises(ConfigError, match=r"reference.profile.h: h and eta need one value per layer"):
        from_dict({**base, "reference": {"profile": {"h": [1.0, 2.0], "eta": [1.0]}}}, "x", "x.toml")
    with pytest.raises(ConfigError, match=r"reference.velocity: must be > 0"):
        from_dict({**base, "reference": {"velocity": -1.0}}, "x", "x.toml")


MULTILAYER_REDUCED = ["domains.dpd.params.box=[6.0, 6.0, 6.0]", "domains.fdm.params.channel.y0=3.0",
                      "run.t_end=576.0", "reference.profile.h=[3.0, 10.0]", "reference.profile.owned.dpd=[0.0, 3.0]",
                      "reference.profile.owned.fdm=[3.0, 13.0]", "reference.length=13.0"]


def test_multilayer_couette_case_loads_with_its_reference():
    case = load_case("two-layer-couette-dpd-fdm")
    p = case.reference.profile
    tau = 2.0 / (8.0 / 0.876 + 10.0 / 0.438)
    assert p.u(8.0) == pytest.approx(8.0 * tau / 0.876)
    assert case.domains["fdm"].params.channel.nu * case.domains["fdm"].params.channel.density == \
        pytest.approx(p.eta[1])
    assert case.domains["dpd"].units.nu * case.domains["dpd"].params.rho == pytest.approx(p.eta[0])


@pytest.mark.timeout(900)
def test_multilayer_couette_reduced(tmp_path):
    """DPD (eta 0.876) on [0, 3] + overlap to 5, FDM (eta 0.438) on [3, 13], U = 2, flux imposition:
    the steady profile within 3 % of U of the two-layer reference in both domains (measured 0.7 %),
    while the one-fluid series is 9 % off (the reference discriminates); density flat to 5 %."""
    m = couplet_run("two-layer-couette-dpd-fdm", tmp_path, *MULTILAYER_REDUCED, timeout=600)["metrics"]
    assert m["max_profile_error"] < 0.03
    assert m["profile_error_dpd"] < 0.03 and m["profile_error_fdm"] < 0.03
    assert m["mean_error_steady"] > 0.05          # the single-fluid start-up series misses the viscosity jump
    assert m["density_flatness"] < 0.05 and m["mass_mismatch"] == 0


FDM_IN_OWN_UNITS = ["domains.fdm.units.length=2.0", "domains.fdm.units.time=4.0", "domains.fdm.units.mass=8.0",
                    "domains.fdm.params.channel.y0=1.5", "domains.fdm.params.channel.L=5.0",
                    "domains.fdm.params.channel.dt=0.018", "domains.fdm.params.channel.u_top=4.0"]
TIMINGS = ("_s", "_per_s", "coupling_share", "cpu")


@pytest.mark.timeout(900)
def test_a_domain_in_its_own_units_gives_the_same_run(tmp_path):
    """The FDM of the reduced two-layer case in units of length 2, time 4 and mass 8 (nu = 0.146 and
    density 3 in them too; every conversion a power of two, so exact): its grid, steps and stress in
    those units, and every metric of both programs bit-identical to the run in case units."""
    short = [*MULTILAYER_REDUCED, "run.t_end=72.0", "coupling.t_equil=8.0"]
    metrics = []
    for extra in ([], FDM_IN_OWN_UNITS):
        out = tmp_path / ("own" if extra else "case")
        summary = couplet_run("two-layer-couette-dpd-fdm", out, *short, *extra, timeout=600)
        metrics.append({k: v for k, v in summary["metrics"].items() if not any(t in k for t in TIMINGS)})
    assert summary["config"]["domains"]["fdm"]["units"]["velocity"] == 0.5
    assert metrics[0] == metrics[1]
    assert len(metrics[0]) > 20 and metrics[0]["max_profile_error"] > 0


@pytest.mark.slow
@pytest.mark.timeout(1800)
def test_two_layer_poiseuille_reduced(tmp_path):
    """Body force g = 0.01 in both fluids, walls at rest, H = 13 (peak 1.171): the steady profile
    within 5 % of the peak in both domains at this size (measured 2.9 %: one realisation of 540 fluid
    particles, and the flux method's stress sits on the layer, 0.5 below the line where it is sampled)."""
    m = couplet_run("two-layer-poiseuille-dpd-fdm", tmp_path, *MULTILAYER_REDUCED, "reference.velocity=1.171",
                    timeout=600)["metrics"]
    assert m["max_profile_error"] < 0.05
    assert m["density_flatness"] < 0.05 and m["mass_mismatch"] == 0


THREE_REDUCED = ["domains.wall.params.box=[6.0, 5.0, 6.0]", "domains.mid.params.box=[6.0, 6.0, 6.0]",
                 "domains.mid.units.origin=[2.0]", "domains.fdm.params.channel.y0=6.0",
                 "domains.fdm.params.channel.L=6.0", "domains.fdm.params.channel.ny=24", "run.t_end=576.0",
                 "reference.profile.h=[12.0]", "reference.profile.owned.wall=[0.0, 3.0]",
                 "reference.profile.owned.mid=[3.0, 7.0]", "reference.profile.owned.fdm=[6.0, 12.0]",
                 "reference.length=12.0"]


def overlap_continuity(run, origin: float) -> list[float]:
    """(u_wall - u_mid) / its standard error at the cells the two particle domains share, over the
    steady window (the last quarter of the intervals; interval means taken as independent)."""
    w, m = np.load(run / "wall" / "history.npz"), np.load(run / "mid" / "history.npz")
    q = len(w["t"]) // 4
    out = []
    for y in m["y"] + origin:
        i = np.flatnonzero(np.isclose(w["y"], y))
        if len(i):
            j = np.flatnonzero(np.isclose(m["y"] + origin, y))[0]
            a, b = w["u"][-q:, i[0]], m["u"][-q:, j]
            out.append((a.mean() - b.mean()) / np.hypot(a.std(ddof=1), b.std(ddof=1)) * np.sqrt(q))
    return out


@pytest.mark.timeout(900)
def test_three_domain_couette_reduced(tmp_path):
    """DPD [0, 4] | DPD [2, 8] (two-sided, placed by its units' origin) | FDM [6, 12], U = 2, 6 x 6
    cross-section, t nu / H^2 = 1.2: the steady profile within 3 % of U in every subdomain (measured
    0.9 / 1.0 / 0.2 %), the two particle domains' steady means equal within 3 standard errors at the
    overlap cells (measured 0.9 and 0.5), density flat to 5 % near every truncation line (1.8 %)."""
    m = couplet_run("three-domain-couette-dpd-dpd-fdm", tmp_path, *THREE_REDUCED, timeout=600)["metrics"]
    assert m["max_profile_error"] < 0.03
    assert all(m[f"profile_error_{d}"] < 0.03 for d in ("wall", "mid", "fdm"))
    assert m["density_flatness"] < 0.05 and m["mass_mismatch"] == 0
    z = overlap_continuity(tmp_path, 2.0)
    assert len(z) == 2 and max(abs(v) for v in z) < 3.0


@pytest.mark.slow
@pytest.mark.parametrize("case", ["triple-decker-couette", "three-domain-couette-dpd-dpd-fdm",
                                  "two-layer-couette-dpd-fdm",
                                  "two-layer-poiseuille-dpd-fdm"])
@pytest.mark.timeout(3600)
def test_full_size(tmp_path, case):
    """Full size (3-8 min each on one busy core per program): the case's own checks."""
    couplet_run(case, tmp_path, strict=True, timeout=3600)


TRIPLE_REDUCED = ["domains.md.params.box=[6.0, 11.0, 6.0]", "domains.mid.params.box=[6.0, 6.0, 6.0]"]


@pytest.mark.timeout(900)
def test_triple_decker_couette_runs_each_program_in_its_own_units(tmp_path):
    """Ten exchanges of the chain at cross-sections of 6: the MD (sigma = 0.394, tau = 1.6 case units)
    runs 900 steps and the DPD 180 per exchange of 7.2, the MD's run ends at its own t = 45, and no
    particle is gained or lost. (At this cross-section the steady profile is noise-limited, 5.9 % of U
    measured over the whole run; the steady checks are the shipped size's, test_full_size.)"""
    summary = couplet_run("triple-decker-couette", tmp_path, *TRIPLE_REDUCED, "run.t_end=72.0",
                          "domains.md.params.coupling.t_equil=10.0", "domains.mid.params.coupling.t_equil=20.0")
    assert summary["domains"]["md"]["steps"] == 10 * 900 and summary["domains"]["mid"]["steps"] == 10 * 180
    progress = json.loads((tmp_path / "md" / "progress.json").read_text())
    assert progress["t"] == pytest.approx(45.0) and progress["t_end"] == pytest.approx(45.0)
    assert summary["metrics"]["mass_mismatch"] == 0
    md_cells = np.load(tmp_path / "md" / "history.npz")
    assert md_cells["y"].max() < 8.0 and len(md_cells["t"]) == 11          # own units: sigma, 11 stamps
    assert md_cells["t"][-1] == pytest.approx(45.0)


def test_md_body_force_only_in_the_hybrid_mode():
    from couplet.solvers.md.config import Params as MDParams

    with pytest.raises(ValueError, match="body_force"):
        MDParams(body_force=0.1)
    case = load_case("triple-decker-poiseuille")
    md, mid = case.domains["md"], case.domains["mid"]
    # one acceleration in case units: g_MD sigma / tau_MD^2 = g_DPD
    assert md.params.body_force * md.units.factor("acceleration") == pytest.approx(mid.params.body_force, rel=1e-5)
    assert case.reference.profile.forcing == pytest.approx(mid.params.rho * mid.params.body_force)
