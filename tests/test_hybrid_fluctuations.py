"""Fluctuations in the examined region of the hybrid DPD + FDM Couette case (scripts/hybrid_fluctuations.py):
the transverse ACF of delta v_x at k = (0, 0, 2 pi n / L_z), n = 1, 2, per 1-wide cell of the DPD
region, against a periodic DPD run of the same fluid sampled in the same slabs."""
import importlib.util
from pathlib import Path

import numpy as np
import pytest

from couplet.solvers.particles.coupling_params import CouplingParams

SCRIPT = Path(__file__).resolve().parent.parent / "scripts" / "hybrid_fluctuations.py"
# a 4 x 6 x 4 DPD region (288 particles, layer [5, 6)), the FDM on [4, 16]; 80 intervals of 180 steps
REDUCED = ["--t-end", "576", "--box", "4", "--set", "domains.dpd.params.box=[4.0, 7.0, 4.0]",
           "--set", "domains.fdm.params.channel.y0=4.0", "--set", "domains.fdm.params.channel.L=12.0",
           "--set", "domains.fdm.params.channel.ny=48"]


def _script():
    spec = importlib.util.spec_from_file_location("hybrid_fluctuations", SCRIPT)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_maxwell_buffer_intrudes_in_its_layer_and_next_to_it_only(tmp_path):
    """Reduced size, Maxwell buffer: in the layer itself the ACF is far from the periodic run's
    (RMS over two decay times > 0.2 for both k: the reset every step decorrelates the layer; measured
    0.355 / 0.286), in the cell next to it still off (k1 > 0.05; measured 0.084, noise floor 0.020),
    and from a gap of 1 on within 0.05 for both k (measured <= 0.020, floors 0.011-0.024: about two
    noise floors). The cell at the frozen wall is the wall's intrusion, not a gap result (skipped).
    The two sources: the truncation alone (no constraint, at rest) deviates far less, so the buffer's
    deviation is its own: layer and next cell k1 below half the buffer's (measured 0.092 / 0.023
    against 0.355 / 0.084), gaps 1 and 2 within 0.05 (0.027 at most)."""
    mod = _script()
    out = mod.main(["--out", str(tmp_path), "--methods", "maxwell_buffer", "--truncation", *REDUCED])
    res = out["maxwell_buffer"]
    by_gap = {r["gap"]: r for r in res if not r["wall"]}
    alone = {r["gap"]: r for r in out["truncation_only"] if not r["wall"]}
    for gap in (-1.0, 0.0):
        assert alone[gap]["rms_k1"] < 0.5 * by_gap[gap]["rms_k1"]
    for gap in (1.0, 2.0):
        assert alone[gap]["rms_k1"] < 0.05 and alone[gap]["rms_k2"] < 0.05
    layer = by_gap[-1.0]
    assert layer["rms_k1"] > 0.2 and layer["rms_k2"] > 0.2
    assert by_gap[0.0]["rms_k1"] > 0.05
    for gap in (1.0, 2.0):
        assert by_gap[gap]["rms_k1"] < 0.05 and by_gap[gap]["rms_k2"] < 0.05
    assert (tmp_path / "fluctuations.png").stat().st_size > 1000
    assert "maxwell_buffer" in (tmp_path / "fluctuations.md").read_text()
    spec = importlib.util.spec_from_file_location("hybrid_tables", SCRIPT.parent / "hybrid_tables.py")
    tables = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(tables)
    row = tables.load(tmp_path / "maxwell_buffer")       # the closing-note tables from the run's summary.json
    assert (row["method"], row["gap"], row["mass"]) == ("maxwell_buffer", 1.0, 0.0)
    assert 0.0 < row["share"] < 1.0 and "| maxwell_buffer | 1 | 1 |" in tables.tables([row])


def test_rms_table_gaps_and_window():
    """The table's bookkeeping on synthetic ACFs: gaps from each cell's top to the layer, the wall cell
    marked, the RMS over the reference's first two decay times (e^-2), the floor from the block errors."""
    mod = _script()
    t = np.arange(41) * 0.2
    c = np.stack([np.exp(-t / 3.0), np.exp(-t / 0.8)])
    ref = {"k": np.zeros((2, 3)), "acf": c, "err": np.full((2, 41), 0.01)}
    hyb = {"edges": np.array([[0.0, 1.0], [1.0, 2.0], [2.0, 3.0]]), "err": np.full((3, 2, 41), 0.01),
           "acf": np.stack([c, c + 0.05, c])}
    rows = mod.rms_table(hyb, ref, layer_bottom=2.0)
    assert [r["gap"] for r in rows] == [-1.0, 0.0, 1.0] and [r["wall"] for r in rows] == [False, False, True]
    assert rows[1]["rms_k1"] == pytest.approx(0.05) and rows[0]["rms_k1"] == 0.0
    assert rows[0]["floor_k2"] == pytest.approx(0.01 * np.sqrt(2))
    assert mod.window(c[0]) == int(np.flatnonzero(c[0] < np.exp(-2))[0]) + 1


def test_mode_parameters_refused():
    """Bad values at construction; at `couplet check`, lags too long for the run's samples (name the key)."""
    from couplet.interface.errors import ConfigError
    from couplet.run.case import load_case

    with pytest.raises(ConfigError, match="modes_lag = 10: 200 sample lags"):
        load_case("hybrid-couette-md-fdm", ["run.t_end=57.6", "coupling.modes_every=10"])
    load_case("hybrid-couette-md-fdm", ["run.t_end=57.6", "coupling.modes_every=10", "coupling.modes_lag=2.0"])
    for kw, key in (({"modes_every": -1}, "modes_every"), ({"modes": (0,)}, "modes"), ({"modes_lag": 0.0}, "modes_lag")):
        with pytest.raises(ValueError, match=key):
            CouplingParams(**kw)
