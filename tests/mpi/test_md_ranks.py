"""Rank independence of the MD solver: 1 rank (Verlet lists) and 2 ranks give the same trajectory
with the DPD thermostat on, for an LJ fluid and for a FENE melt whose bonds cross the rank
boundary. On 2 ranks the LJ fluid runs Verlet lists with a ghost plan in Newton mode where the
bricks are wide enough for ghosts of rc + skin (box 11.4), cells every step where they are not
(box 10.4); the melt (ghosts on both sides for the bonds) runs cells at box 7 and lists at box 8.
In-process twin: test_md_dynamics.test_cell_and_verlet_search_...
"""
import h5py
import numpy as np
import pytest

from couplet.run.launch import run_case

pytestmark = pytest.mark.mpi


def final_state(path):
    with h5py.File(path / "md" / "particles.h5") as f:
        g = f[sorted(f)[-1]]
        return g["id"][()], g["x"][()], g["v"][()], int(g.attrs["step"])


def run(tmp_path, case, ranks, overrides):
    out = tmp_path / f"{case}-{ranks}"
    summary = run_case(case, out=out, quiet=True, overrides=[f"domains.md.ranks={ranks}", *overrides])
    assert summary["status"] == "ok", summary["error"]
    return summary, final_state(out)


LJ = ['domains.md.params.thermostat="dpd"', "domains.md.params.gamma=2.0", "run.t_equil=0.5", "run.t_end=1.0",
      "domains.md.params.drift_steps=50"]
MELT = ["domains.md.params.dt=0.005", "run.t_equil=0.25", "run.t_end=0.75",
        "domains.md.params.drift_steps=50", "domains.md.params.structure_every=50"]


@pytest.mark.parametrize("case,overrides,lists_on_two", [
    ("lj-fluid", ["domains.md.params.box=[10.4, 6.0, 6.0]", *LJ], False),
    ("lj-fluid", ["domains.md.params.box=[11.4, 6.0, 6.0]", *LJ], True),
    ("polymer-melt", ["domains.md.params.box=[7.0, 7.0, 7.0]", "domains.md.params.pushoff_steps=200", *MELT], False),
    ("polymer-melt", ["domains.md.params.box=[8.0, 8.0, 8.0]", "domains.md.params.pushoff_steps=400", *MELT], True),
])
def test_one_and_two_ranks_give_the_same_trajectory(tmp_path, case, overrides, lists_on_two):
    s1, (id1, x1, v1, step1) = run(tmp_path, case, 1, overrides)
    s2, (id2, x2, v2, step2) = run(tmp_path, case, 2, overrides)
    assert s1["metrics"]["ranks"] == 1 and s2["metrics"]["ranks"] == 2
    assert s1["metrics"]["verlet_builds"] > 0
    if lists_on_two:      # the same positions trigger the same builds
        assert s2["metrics"]["verlet_builds"] == s1["metrics"]["verlet_builds"]
    else:
        assert s2["metrics"]["verlet_builds"] == 0
    assert step1 == step2 > 100
    np.testing.assert_array_equal(id1, id2)
    box = np.asarray(s1["config"]["domains"]["md"]["params"]["box"])
    d = x1 - x2
    assert np.abs(d - box * np.round(d / box)).max() < 1e-7
    np.testing.assert_allclose(v1, v2, atol=1e-6)
    for key in ("pressure", "potential_energy_per_particle", "kT"):
        assert s1["metrics"][key] == pytest.approx(s2["metrics"][key], rel=1e-8)


def test_three_ranks_with_verlet_lists_follow_one_rank(tmp_path):
    """3 bricks along x: each rank's lower and upper neighbours differ, so the ghost refresh and
    the Newton-mode force return go to two ranks (on 2 ranks both are the same one)."""
    overrides = ["domains.md.params.box=[17.4, 6.0, 6.0]", *LJ]
    s1, (id1, x1, v1, step1) = run(tmp_path, "lj-fluid", 1, overrides)
    s3, (id3, x3, v3, step3) = run(tmp_path, "lj-fluid", 3, overrides)
    assert s3["metrics"]["ranks"] == 3 and s3["metrics"]["verlet_builds"] == s1["metrics"]["verlet_builds"] > 0
    assert step1 == step3 > 100
    np.testing.assert_array_equal(id1, id3)
    d = x1 - x3
    assert np.abs(d - np.array([17.4, 6.0, 6.0]) * np.round(d / [17.4, 6.0, 6.0])).max() < 1e-7
    np.testing.assert_allclose(v1, v3, atol=1e-6)
    for key in ("pressure", "potential_energy_per_particle", "kT"):
        assert s1["metrics"][key] == pytest.approx(s3["metrics"][key], rel=1e-8)
