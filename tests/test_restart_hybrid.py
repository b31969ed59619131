"""Coupled restart of the hybrid DPD program and its FDM channel (hybrid-couette-dpd-fdm): a job
stopped halfway and restarted from its checkpoints equals the uninterrupted job bit for bit."""
import numpy as np
import pytest

from couplet.interface.errors import ConfigError
from couplet.run.case import load_case
from couplet.run.launch import run_case
from couplet.run.replay import compare

SMALL = ["domains.dpd.params.box=[6.0, 6.0, 6.0]", "domains.fdm.params.channel.y0=3.0",
         "domains.fdm.params.channel.L=10.0", "domains.fdm.params.channel.ny=40",
         "domains.fdm.params.channel.windows=1", "run.t_end=28.8", "coupling.t_equil=4.0"]
TIMINGS = {"setup_s", "loop_s", "coupling_s", "coupling_share", "constraint_s", "particle_steps_per_s"}


@pytest.mark.mpi
def test_hybrid_dpd_stopped_halfway_and_restarted_equals_the_uninterrupted_run(tmp_path):
    base = SMALL + ["coupling.constraint=maxwell_buffer"]       # the Maxwell buffer: its random stream too
    whole = run_case("hybrid-couette-dpd-fdm", out=tmp_path / "whole", quiet=True, overrides=base)
    assert whole["status"] == "ok", whole["error"]
    half = run_case("hybrid-couette-dpd-fdm", out=tmp_path / "half", quiet=True,
                    overrides=base + ["run.checkpoint_every=7.2", "run.stop_at=14.4"])
    assert half["status"] == "stopped", half["error"]
    assert {d["stopped_at"] for d in half["domains"].values()} == {14.4}
    rest = run_case("hybrid-couette-dpd-fdm", out=tmp_path / "rest", quiet=True,
                    overrides=base + [f"run.restart={tmp_path / 'half'}"])
    assert rest["status"] == "ok", rest["error"]
    same = {k: v for k, v in whole["metrics"].items() if k not in TIMINGS}
    assert {k: v for k, v in rest["metrics"].items() if k not in TIMINGS} == same
    assert same["truncation_crossings"] > 0
    a, b = np.load(tmp_path / "whole" / "dpd" / "history.npz"), np.load(tmp_path / "rest" / "dpd" / "history.npz")
    assert len(a["t"]) == 5
    for key in a.files:
        np.testing.assert_array_equal(a[key], b[key])
    for domain in ("dpd", "fdm"):
        assert compare(tmp_path / "whole" / domain, tmp_path / "rest" / domain)["identical"]


def test_other_particle_solvers_still_refuse_a_coupled_checkpoint():
    with pytest.raises(ConfigError, match="hybrid-couette-md-fdm.*domain 'md'.*no coupled checkpoint"):
        load_case("hybrid-couette-md-fdm", ["run.checkpoint_every=7.2"])
    load_case("hybrid-couette-dpd-fdm", ["run.checkpoint_every=7.2"])
