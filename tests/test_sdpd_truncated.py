"""The truncated SDPD domain (cases/sdpd-truncated): the equilibrium buffer, the nested-zone modes, the case
at reduced size in-process (truncated against periodic) and at full size opt-in."""
import numpy as np
import pytest
from case_runs import run_checked

from couplet.interface.errors import ConfigError
from couplet.run.case import load_case
from couplet.run.twin import run_inprocess
from couplet.solvers.particles.fluctuations import mode_sums
from couplet.solvers.particles.zone_modes import ZoneModeSampler, zone_slab_edges
from couplet.solvers.sph.build import build
from couplet.solvers.sph.physics import BUFFER, FLUID


def test_zone_modes_are_the_modes_of_the_particles_in_each_zone():
    """Summing rings and core gives exactly mode_sums over the particles inside [lo + g, hi - g)."""
    rng = np.random.default_rng(3)
    x = rng.uniform(0, 1, (400, 3)) * [4.0, 5.0, 2.0]
    v = rng.normal(size=(400, 3))
    ks = np.array([[2 * np.pi / 4, 0, 0], [0, 0, 2 * np.pi / 2]])
    gaps = [0.0, 0.7, 1.5]
    s = ZoneModeSampler(ks, 0.5, 4.5, gaps, axis=1)
    s.sample(x, v, 2.0)
    assert zone_slab_edges(0.5, 4.5, gaps).tolist() == [0.5, 1.2, 2.0, 3.0, 3.8, 4.5]
    for i, g in enumerate(gaps):
        sel = (x[:, 1] >= 0.5 + g) & (x[:, 1] < 4.5 - g)
        row = s.series[i].raw()[0]
        assert row[-3] == sel.sum() and row[-2] == pytest.approx(2.0 * sel.sum())
        assert row[:-3] == pytest.approx(mode_sums(x[sel], v[sel], 2.0, ks).ravel(), rel=1e-12, abs=1e-9)
    with pytest.raises(ValueError, match="along the zones"):
        ZoneModeSampler([[0, 1.0, 0]], 0, 1, [0.0])
    with pytest.raises(ValueError, match="leaves no zone"):
        zone_slab_edges(0.0, 2.0, [0.0, 1.0])


SMALL = ["problem.box=[5.0, 5.5, 2.5]", "domains.sph.params.zone_gaps=[0.0, 0.5, 1.0]",
         "domains.sph.params.modes_k=[[1, 0, 0]]", "domains.sph.params.modes_blocks=8",
         "domains.sph.params.modes_max_lag=3.0", "domains.sph.params.zone_height=4.0"]


def test_buffer_stays_a_lattice_at_the_equilibrium_temperature_and_keeps_the_fluid_out():
    """The buffer rows neither move nor get kicked; their velocities are Maxwellian at kT; reflection keeps
    every fluid particle in [0, Y0)."""
    case = load_case("sdpd-truncated", SMALL + ["domains.sph.params.zone_reference=\"\""])
    p = case.domains["sph"].params
    setup = build(p.problem, p, seed=2)
    s, ebc = setup.system, setup.ebc
    s.start()
    buf0 = {int(i): tuple(x) for i, x in zip(s.p.id[:s.p.n], s.p.x[:s.p.n]) if ebc.is_buffer[i]}
    v2 = []
    for _ in range(200):
        s.step()
        rows = np.flatnonzero(s.mode[:s.p.n] == BUFFER)
        v2.append(s.p.v[rows] ** 2)
    rows = np.flatnonzero(s.mode[:s.p.n] == BUFFER)
    assert len(rows) == len(buf0) == 10 * 3 * 5
    assert all(buf0[int(i)] == tuple(x) for i, x in zip(s.p.id[rows], s.p.x[rows]))
    # drawn after the drift (what the force pass sees) and kept to the next step's impose, which zeroes them
    kT_buffer = s.fluid.mass * np.concatenate(v2).mean()
    assert kT_buffer == pytest.approx(p.problem.kT, rel=0.03)        # 200 x 450 numbers: 0.5 % error
    s.constraint.impose(s, s.t)
    assert not s.p.v[rows].any()
    y = s.physical(s.fluid_rows(FLUID))[:, 1]
    assert y.min() >= 0.0 and y.max() < ebc.y0 == 4.0
    # a fluid particle past either face is mirrored back, its v_y reversed (origin 0: a periodic box)
    a, b = s.fluid_rows(FLUID)[:2]
    s.p.x[[a, b], 1] = [4.1, -0.05]
    s.p.v[[a, b], 1] = [0.3, -0.2]
    before = ebc.reflections
    ebc.after_drift(s)
    assert s.p.x[[a, b], 1] == pytest.approx([3.9, 0.05]) and s.p.v[[a, b], 1].tolist() == [-0.3, 0.2]
    assert ebc.reflections == before + 2
    assert ebc.metrics()["buffer_density_std"] > 0


def test_kriging_conditions_the_buffer_density_on_the_fluid_next_to_it():
    """Simple kriging in the two limits: densities uncorrelated beyond r = 0 give the unconditional Gaussian
    (mean, var (1 + nugget)); fully correlated ones give the neighbours' value with almost no spread."""
    case = load_case("sdpd-truncated", SMALL + ['domains.sph.params.ebc_density="kriging"'])
    p = case.domains["sph"].params
    spatial = {"r": np.linspace(0.05, 2.35, 24), "density": np.zeros(24)}
    setup = build(p.problem, p, seed=2, spatial=spatial)
    s, ebc = setup.system, setup.ebc
    s.start()
    fluid, rows = s.fluid_rows(FLUID), np.flatnonzero(s.mode[:s.p.n] == BUFFER)
    s.d[fluid] = 9.0
    drawn = ebc._kriged(s, rows, fluid, 8.0, 0.01)
    assert drawn.mean() == pytest.approx(8.0, abs=0.02) and drawn.var() == pytest.approx(0.0105, rel=0.2)
    ebc.corr_c[:] = 1.0
    drawn = ebc._kriged(s, rows, fluid, 8.0, 0.01)
    lam = 12 / (12 + 0.05)                   # K neighbours, correlation 1, nugget 0.05
    assert drawn.mean() == pytest.approx(8.0 + lam, abs=0.005) and drawn.std() < 0.03


def test_truncated_domain_zones_against_the_periodic_run_small(tmp_path):
    """550 lattice points, box 5 x 5.5 x 2.5, t = 10..40: the periodic run writes the zones' reference, the
    truncated run (fluid y < 4, buffer 1.5) is measured against it in the zones y in [g, 4 - g).

    TOLERANCES (this size): kT within 3 % (statistical error about 1 %); the density m <N>/V within 2 %
    (the full case: 0.6-0.9 % dense with a gap, the faces depleted; measured 0.9 % here); the ACFs
    (30 lags, 8 blocks; block errors about 0.05 a lag) within 0.3 where there is a gap; the velocity
    correlation below 0.05."""
    over = SMALL + ["run.t_end=40", "run.t_equil=10"]
    per = run_inprocess("sdpd-truncated", tmp_path / "per", over + ["domains.sph.params.ebc_width=0",
                                "domains.sph.params.zone_height=4.0", "domains.sph.params.zone_reference=\"\""])["sph"]
    ref = tmp_path / "per" / "sph" / "zones.h5"
    tr = run_inprocess("sdpd-truncated", tmp_path / "tr", over + [f"domains.sph.params.zone_reference=\"{ref}\""])["sph"]
    assert per["zone_count_g0"] == pytest.approx(400, rel=0.05) and tr["zone_count_g0"] == 400
    assert tr["zone_density_var_g0"] == 0.0 < per["zone_density_var_g0"]    # the fluid slab is closed
    for i in range(3):
        assert tr[f"kT_rel_error_g{i}"] < 0.03
        assert tr[f"density_rel_error_g{i}"] < 0.02
    for i in (1, 2):
        assert tr[f"acf_dev_g{i}"] < 0.3
    assert tr["acf_dev_growth"] < 0.1                # noise of one zone against the next, this size
    assert tr["velocity_corr_max"] < 0.05 and per["velocity_corr_max"] < 0.05
    assert (tmp_path / "tr" / "sph" / "zones.png").stat().st_size > 10000


def test_truncated_domain_refuses_what_it_cannot_do():
    with pytest.raises(ConfigError, match="ebc_width"):
        load_case("sdpd-truncated", ["problem.kT=0.0"])
    with pytest.raises(ConfigError, match="modes_every"):
        load_case("sdpd-truncated", ["domains.sph.params.modes_every=4"])
    with pytest.raises(ConfigError, match="kriging"):
        load_case("sdpd-truncated", ['domains.sph.params.ebc_density="kriging"', 'domains.sph.params.zone_reference=""'])
    with pytest.raises(ConfigError, match="zone_gaps"):
        load_case("sdpd-truncated", ["domains.sph.params.zone_gaps=[0.0, 3.0]"])
    case = load_case("sdpd-truncated", ["domains.sph.params.ebc_width=1.0"])
    p = case.domains["sph"].params
    with pytest.raises(ValueError, match="at least the kernel support rc"):
        build(p.problem, p)


@pytest.mark.slow
def test_sdpd_truncated_full_case_meets_its_metrics(tmp_path):
    run_checked("sdpd-truncated", tmp_path)
