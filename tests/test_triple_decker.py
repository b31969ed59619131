"""The Triple-Decker's Poiseuille chain: the exchange geometry that removed its 4-6 % deficit (the case's
README), the chain model that explains it, and the particle-only scene of the Couette case."""
import importlib.util
import sys
from pathlib import Path

import numpy as np
import pytest

from couplet.run.case import load_case

ROOT = Path(__file__).resolve().parent.parent


def chain_model():
    """scripts/triple_decker_chain_model.py under its own name (numba's cache refers to it by that name)."""
    name = "triple_decker_chain_model"
    if name not in sys.modules:
        spec = importlib.util.spec_from_file_location(name, ROOT / "scripts" / f"{name}.py")
        sys.modules[name] = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(sys.modules[name])
    return sys.modules[name]


def case_geometry(name):
    """(md region, md bin, mid region, mid bin, layer widths (md, mid), fdm y0) in case units."""
    case = load_case(name)
    md, mid, fdm = case.domains["md"], case.domains["mid"], case.domains["fdm"]
    sigma = md.units.factor("length")
    md_hi = (md.params.box[1] - md.params.wall_thickness) * sigma
    lo = mid.units.origin[0]
    return ((0.0, md_hi), md.params.coupling.bin * sigma, (lo, lo + mid.params.box[1]), mid.params.coupling.bin,
            (md.params.coupling.layer * sigma, mid.params.coupling.layer), fdm.params.channel.y0)


def nearest_two(centres, q):
    return centres[np.argsort(np.abs(centres - q))[:2]]


def test_poiseuille_targets_come_from_free_cells_and_the_dirichlet_points_overlap():
    """Each target is interpolated (pseudo_linear: the two nearest cell centres) from cells outside the
    sender's constraint layers, the FDM's Dirichlet point is a DPD cell centre, and the MD's Dirichlet
    point (its layer's inner edge) lies at least 1 above the DPD's bottom one: the sampling bias the
    chain amplifies (README) is small and the amplification too. The Couette geometry, kept by
    triple-decker-couette (a line is sampled without bias), fails all three."""
    (md_lo, md_hi), md_bin, (lo, hi), mid_bin, (md_layer, layer), y0 = case_geometry("triple-decker-poiseuille")
    mid_c = lo + (np.arange(round((hi - lo) / mid_bin)) + 0.5) * mid_bin
    free = (mid_c > lo + layer) & (mid_c < hi - layer)
    for q in (md_hi - md_layer, md_hi):                       # the MD's top-layer edges
        assert all(free[np.isin(mid_c, nearest_two(mid_c, q))])
    assert np.min(np.abs(mid_c - y0)) < 1e-9 and lo + layer < y0 < hi - layer
    assert (md_hi - md_layer) - (lo + layer) >= 1.0
    (_, md_hi), _, (lo, hi), mid_bin, (md_layer, layer), y0 = case_geometry("triple-decker-couette")
    mid_c = lo + (np.arange(round((hi - lo) / mid_bin)) + 0.5) * mid_bin
    assert (md_hi - md_layer) - (lo + layer) < 0.3 and np.min(np.abs(mid_c - y0)) > 0.4


@pytest.mark.timeout(300)
def test_chain_model_old_geometry_settles_low_the_case_within_one_and_a_half_percent():
    """The deterministic chain (scripts/triple_decker_chain_model.py: diffusion, relaxation layers,
    interval cell means, pseudo_linear fetches) to t = 576: the Couette geometry on Poiseuille flow
    settles 4.9-6.2 % of the peak below the parabola (the particle run: 4.5 %), the shipped geometry
    1.1-1.2 %; all below it."""
    m = chain_model()
    old = m.run(**m.GEOMETRIES["old"], t_end=576.0)
    new = m.run(**m.GEOMETRIES["case"], t_end=576.0)
    assert min(m.owned_error(old, m.GEOMETRIES["old"])) > 0.04
    assert max(m.owned_error(new, m.GEOMETRIES["case"])) < 0.015
    assert all(np.mean(e) < 0 for _, e in old + new)
    g = m.GEOMETRIES["case"]
    (md_lo, md_hi), _, mid, mid_bin, _, y0 = case_geometry("triple-decker-poiseuille")
    assert (g["md_hi"], *g["mid"], g["mid_bin"], g["y0"]) == pytest.approx((md_hi, *mid, mid_bin, y0))


def test_particle_only_scene_is_the_couette_case_in_atoms():
    """triple-decker-couette-md-only: the same channel, fluid, units and exchange interval, atoms up to
    29.5 sigma (11.6 of the 12 case units), a strip of FDM carrying the moving wall."""
    td, solo = load_case("triple-decker-couette"), load_case("triple-decker-couette-md-only")
    md, md1 = td.domains["md"], solo.domains["md"]
    for key in ("length", "time", "mass", "velocity"):
        assert md1.units.factor(key) == md.units.factor(key)
    for key in ("rho", "T", "dt", "gamma", "thermostat", "wall_thickness"):
        assert getattr(md1.params, key) == getattr(md.params, key)
    assert md1.params.box[0] == md.params.box[0] and md1.params.box[2] == md.params.box[2]
    top = (md1.params.box[1] - md1.params.wall_thickness) * md1.units.factor("length")
    assert 11.5 < top < td.reference.length and solo.domains["fdm"].params.channel.u_top == 2.0
    assert solo.run.dt_comm == td.run.dt_comm and solo.run.t_end == td.run.t_end
