"""The Maxwell buffer in the LJ MD hybrid: why it disturbed the density next to the truncation line,
and the reduced case with the fix (the buffer resets from time 0 on, not during the rest
equilibration in which the adaptive boundary force iterates: constraints.MaxwellBuffer)."""
import json
import subprocess
import sys

import numpy as np
import pytest

from couplet.run.case import load_case
from couplet.solvers.md.hybrid import HybridMD, make_lines
from couplet.solvers.particles.constraints import Layers, make_constraint

REDUCED = ["domains.md.params.box=[8.0, 9.0, 8.0]", "domains.fdm.params.channel.y0=3.0",
           "domains.fdm.params.channel.L=10.0", "domains.fdm.params.channel.ny=40", "run.t_end=57.6",
           "domains.fdm.params.channel.windows=3"]


def _lateral_msd(sim, steps: int, layer) -> float:
    """Mean square x-z displacement over `steps` of the fluid atoms at least 0.3 inside the layer at the
    start (an atom that leaves it early moves as the liquid does)."""
    p = sim.md.p
    own = (p.type[: p.n_local] == 0) & (p.x[: p.n_local, 1] >= layer[0] + 0.3) & (p.x[: p.n_local, 1] < layer[1])
    ids = p.id[: p.n_local][own].copy()
    x0 = dict(zip(ids.tolist(), p.x[: p.n_local][own][:, [0, 2]].copy()))
    for _ in range(steps):
        sim.step()
    p = sim.md.p
    rows = np.flatnonzero(np.isin(p.id[: p.n_local], ids))
    d = p.x[rows][:, [0, 2]] - np.array([x0[i] for i in p.id[rows].tolist()])
    box = np.array([sim.P.box[0], sim.P.box[2]])
    d -= box * np.round(d / box)
    return float(np.mean(np.sum(d ** 2, axis=1)))


def test_maxwell_reset_every_step_makes_the_layer_brownian():
    """A reset every step makes the layer's motion a Brownian walk with D = kT dt / 2m (fresh velocity x
    dt per step): 0.0028 for T = 1.1, dt = 0.005, against the liquid's own some 20 times larger; its
    density therefore relaxes over ~100 time units, too slow for the adaptive force's iteration. The
    lateral MSD over 2 time units: within 0.5-1.1 of 4 D t (measured 1.03; the interactions would slow
    it), and at least 5 times below the same atoms' without the reset (measured 39 times)."""
    P = load_case("hybrid-couette-md-fdm", REDUCED[:1]).domains["md"].params
    lines, _ = make_lines(P, 3)
    steps = 400
    msd = {}
    for mode in ("none", "all"):
        sim = HybridMD(P, None, 3, lines)
        y_hi = sim.walls.y_hi
        for _ in range(2000):                     # melt the start lattice
            sim.step()
        layer = (y_hi - 1.0, y_hi)
        if mode == "all":
            sim.constraint = Layers([make_constraint("maxwell_buffer", layer, P.box[0] * P.box[2], 1.0, P.T, P.dt)])
        msd[mode] = _lateral_msd(sim, steps, layer)
    free = 4.0 * (P.T * P.dt / 2.0) * steps * P.dt
    assert 0.5 * free < msd["all"] < 1.1 * free
    assert msd["none"] > 5.0 * msd["all"]


def test_hybrid_couette_md_reduced_maxwell_buffer(tmp_path):
    """Reduced MD case (311 atoms, H = 13, seed 1) with the Maxwell buffer: the density of the fluid
    beyond the buffer (the line's 0.5-wide slabs 1-2.5 below it) flat to 8 %: measured 0.065 / 0.031 /
    0.045 (seeds 1 / 2 / 3), against 0.107 / 0.088 / 0.063 when the buffer also reset during the rest
    equilibration. The buffer's own slabs are left out: their time mean over this short run is as
    noisy as one snapshot (0.03-0.12). Mean error within 12 % of U (seeds: 0.046 / 0.065 / 0.106, the
    transient of one realisation), steady 5 % (0.031 / 0.009 / 0.032); no atom gained or lost."""
    args = [sys.executable, "-m", "couplet.cli", "run", "hybrid-couette-md-fdm", "--out", str(tmp_path),
            "--set", "coupling.constraint=maxwell_buffer"]
    for o in REDUCED:
        args += ["--set", o]
    subprocess.run(args, check=False, capture_output=True, timeout=900)
    m = json.loads((tmp_path / "summary.json").read_text())["metrics"]
    assert m["density_flatness_beyond_layer"] < 0.08
    assert m["max_mean_error"] < 0.12
    assert m["mean_error_steady"] < 0.05
    assert m["mass_mismatch"] == 0


@pytest.mark.slow
@pytest.mark.timeout(3600)
def test_hybrid_couette_md_maxwell_buffer_two_ranks(tmp_path):
    """Full size on 1 and 2 MD ranks (split along x, seed 1): the steady cell means (last quarter)
    agree within 4 combined standard errors per cell (measured 0.4-2.3; two 1-rank seeds differ by up
    to 3.9 of these errors: the realisation's slow part), and both keep the density flat to the
    case's 5 % (measured 0.033 and 0.048)."""
    means = {}
    for ranks in (1, 2):
        out = tmp_path / f"r{ranks}"
        args = [sys.executable, "-m", "couplet.cli", "run", "hybrid-couette-md-fdm", "--out", str(out),
                "--set", "coupling.constraint=maxwell_buffer", "--set", f"domains.md.ranks={ranks}"]
        if ranks == 2:
            args += ["--set", "domains.md.params.grid=[2, 1, 1]"]
        subprocess.run(args, check=False, capture_output=True, timeout=3600)
        m = json.loads((out / "summary.json").read_text())["metrics"]
        assert m["density_flatness"] < 0.05 and m["mass_mismatch"] == 0
        h = np.load(out / "md" / "history.npz")
        tail = slice(3 * len(h["t"]) // 4, None)
        u = h["u"][tail]
        means[ranks] = (u.mean(0), u.std(0) / np.sqrt(len(u) / 10.0))   # intervals correlated: ~10 per block
    (a, ea), (b, eb) = means[1], means[2]
    assert np.all(np.abs(a - b) < 4.0 * np.hypot(ea, eb))
