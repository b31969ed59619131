"""Coupled restart: a two-program job stopped halfway and restarted continues bit for bit."""
import functools
import pickle

import numpy as np
import pytest

from couplet.interface import CouplingError, Hub, create_unifaces, spatial, temporal
from couplet.run.launch import run_case
from couplet.run.replay import compare
from couplet.run.twin import run_in_threads

X = np.linspace(0.0, 1.0, 7)[:, None]
STEPS, HALF = 8, 4


def _side(hub, me, peer, saved, start=None, stop=None, timeout=60.0):
    """Pushes its state, fetches the peer's with a linear-in-time sampler one interval back (needs
    the frame window), and checkpoints (state and interface) at HALF."""
    u = create_unifaces(me, ["i"], 1, timeout, hub=hub)["i"]
    v = np.sin((2 if me == "a" else 5) * X[:, 0])
    n0 = 0
    if start is None:
        u.push(me, X, v)
        u.commit(0.0)
    else:
        if start[me]["interface"] is not None:
            u.restore(pickle.loads(start[me]["interface"]))
        v, n0 = start[me]["v"], start[me]["n"]
    for n in range(n0, STEPS):
        w = u.fetch(peer, X + 0.05, max(0.0, n - 1.5), spatial.Gaussian(0.4, 0.2), temporal.Linear())
        v = 0.9 * v + 0.1 * w
        u.push(me, X, v)
        u.commit(float(n + 1))
        if n + 1 == HALF and stop is not None:
            stop[me] = {"interface": pickle.dumps(u.checkpoint(float(n + 1))), "v": v.copy(), "n": n + 1}
            u.close()
            return
    saved[me] = v
    u.close()


def _job(**kw):
    hub, saved = Hub(), {}
    run_in_threads({a: functools.partial(_side, hub, a, b, saved, **kw) for a, b in (("a", "b"), ("b", "a"))}, 60)
    return saved


def test_interface_state_restored_continues_bit_for_bit():
    whole = _job()
    stop = {}
    _job(stop=stop)
    assert set(stop) == {"a", "b"}
    resumed = _job(start=stop)
    for side in "ab":
        assert resumed[side].tobytes() == whole[side].tobytes()


def test_a_restart_without_the_interface_state_cannot_continue():
    stop = {}
    _job(stop=stop)
    state = pickle.loads(stop["a"]["interface"])
    assert [f[1] for f in state["frames"]] == [0.0, 1.0, 2.0, 3.0, 4.0]   # the frame window, up to the cut
    assert state["last_commit"] == 4.0
    for side in stop.values():
        side["interface"] = None            # the solver's state alone
    with pytest.raises(CouplingError, match=r"fetch\('[ab]'\)"):
        _job(start=stop, timeout=3.0)


def test_checkpoint_must_follow_the_commit_of_its_time():
    hub = Hub()
    out = {}

    def a():
        u = create_unifaces("a", ["i"], 1, 10.0, hub=hub)["i"]
        u.push("a", X, X[:, 0])
        u.commit(1.0)
        with pytest.raises(ValueError, match=r"capture the state at t = 2 right after commit\(2\)"):
            u.checkpoint(2.0)
        out["ok"] = True
        u.close()

    def b():
        u = create_unifaces("b", ["i"], 1, 10.0, hub=hub)["i"]
        u.commit(1.0)
        u.close()

    run_in_threads({"a": a, "b": b}, 30)
    assert out == {"ok": True}


@pytest.mark.mpi
def test_heat_split_stopped_halfway_and_restarted_equals_the_uninterrupted_run(tmp_path):
    lagged = ["run.t_end=0.01", "run.dt_comm=0.001"] + [     # linear in time, one interval back: a window
        f'interfaces.split.fields.u_{s}.temporal={{kind = "linear"}}' for s in ("left", "right")]
    whole = run_case("heat-1d-split", out=tmp_path / "whole", quiet=True, overrides=lagged)
    assert whole["status"] == "ok", whole["error"]
    heat = whole["audits"]["split"]["heat"]       # lagged ghost values: the heat audit no longer balances
    assert heat["intervals"] == 10 and heat["relative"] > 1e-3
    half = run_case("heat-1d-split", out=tmp_path / "half", quiet=True,
                    overrides=lagged + ["run.checkpoint_every=0.0025", "run.stop_at=0.005"])
    assert half["status"] == "stopped", half["error"]
    assert {d["stopped_at"] for d in half["domains"].values()} == {0.005}
    assert half["domains"]["left"]["steps"] == whole["domains"]["left"]["steps"] // 2
    rest = run_case("heat-1d-split", out=tmp_path / "rest", quiet=True,
                    overrides=lagged + [f"run.restart={tmp_path / 'half'}"])
    assert rest["status"] == "ok", rest["error"]
    assert rest["metrics"] == whole["metrics"]
    assert rest["audits"] == whole["audits"]
    for domain in ("left", "right"):
        assert compare(tmp_path / "whole" / domain, tmp_path / "rest" / domain)["identical"]
