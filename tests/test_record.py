"""Record and replay (couplet.interface.record, couplet replay): a recorded partner stream stands in
for the peer, and the replayed program computes bit for bit what it computed in the coupled run."""
import json
import shutil

import h5py
import numpy as np
import pytest

from couplet.interface import CouplingError, Hub, create_unifaces, spatial, temporal
from couplet.interface.record import RECORD_ENV, REPLAY_ENV, ReplayDivergence, digest
from couplet.run.launch import run_case
from couplet.run.replay import replay
from couplet.run.twin import run_in_threads

X = np.linspace(0.0, 1.0, 9)[:, None]


def _a(hub, steps=6):
    """Pushes a field that depends on what it fetches: a replay must reproduce both ways."""
    u = create_unifaces("a", ["i"], 1, 60.0, hub=hub)["i"]
    v = np.sin(3 * X[:, 0])
    for n in range(steps):
        u.push("va", X, v)
        u.commit(float(n))
        v = 0.5 * v + 0.25 * u.fetch("vb", X, float(n), spatial.Exact(), temporal.Exact())
    u.close()


def _b(hub, out, steps=6, gain=1.0):
    u = create_unifaces("b", ["i"], 1, 60.0, hub=hub)["i"]
    w = np.cos(2 * X[:, 0])
    got = []
    for n in range(steps):
        u.push("vb", X, gain * w)
        u.commit(float(n))
        got.append(u.fetch("va", X + 0.01, float(n), spatial.Gaussian(0.3, 0.1), temporal.Exact()))
        w = w + 0.1 * got[-1]
    u.close()
    out["b"] = np.array(got)


def _coupled(hub, out):
    run_in_threads({"a": lambda: _a(hub), "b": lambda: _b(hub, out)}, 30)


def test_digest_sees_every_bit_of_a_frame():
    msg = ("frame", 0.5, {"u": (None, np.array([[1.0], [2.0]]), False)}, 0)
    same = ("frame", 0.5, {"u": (None, np.array([[1.0], [2.0]]), False)}, 0)
    flipped = ("frame", 0.5, {"u": (None, np.array([[1.0], [np.nextafter(2.0, 3.0)]]), False)}, 0)
    assert digest(msg) == digest(same)
    assert digest(msg) != digest(flipped)
    assert digest(msg) != digest(("frame", np.nextafter(0.5, 1.0), msg[2], 0))


def test_one_domain_replayed_alone_is_bit_identical_and_a_changed_program_is_caught(tmp_path, monkeypatch):
    out = {}
    monkeypatch.setenv(RECORD_ENV, str(tmp_path))
    _coupled(Hub(), out)
    monkeypatch.delenv(RECORD_ENV)
    with h5py.File(tmp_path / "b.rank0.h5") as f:        # readable HDF5: frames with their hashes
        first = f["i/m0000000"]
        assert first.attrs["kind"] == "frame" and first.attrs["peer"] == 0 and len(first.attrs["sha256"]) == 64
        np.testing.assert_array_equal(first["0.values"][:, 0], np.sin(3 * X[:, 0]))
    monkeypatch.setenv(REPLAY_ENV, str(tmp_path))
    alone = {}
    _b(Hub(), alone)                                     # no peer: the recording answers
    assert alone["b"].tobytes() == out["b"].tobytes()
    with pytest.raises(ReplayDivergence, match=r"interface 'i': message 0 to 'a' rank 0 \(frame, t = 0\)"):
        _b(Hub(), {}, gain=1.0 + 1e-15)                  # what it sends differs from what a received


def test_a_tampered_recording_fails_its_content_hash(tmp_path, monkeypatch):
    monkeypatch.setenv(RECORD_ENV, str(tmp_path))
    _coupled(Hub(), {})
    with h5py.File(tmp_path / "b.rank0.h5", "a") as f:
        f["i/m0000003/0.values"][0, 0] += 1e-12
    monkeypatch.setenv(REPLAY_ENV, str(tmp_path))
    monkeypatch.delenv(RECORD_ENV)
    with pytest.raises(CouplingError, match=r"m0000003 does not match its content hash"):
        _b(Hub(), {})


def test_replay_asking_for_more_than_was_recorded_fails_without_waiting(tmp_path, monkeypatch):
    monkeypatch.setenv(RECORD_ENV, str(tmp_path))
    _coupled(Hub(), {})
    monkeypatch.setenv(REPLAY_ENV, str(tmp_path))
    monkeypatch.delenv(RECORD_ENV)
    # where a polled b's closing bye in the recorded run, b's extra frame differs from it; where not, the
    # frame goes unchecked and b's next fetch finds the recording at its end (or a's bye, if b polled it)
    with pytest.raises(CouplingError, match=r"message 6 to 'a' rank 0 \(frame, t = 6\) differs .* \(a bye there\)|"
                                            r"waits for data from 'a' after the last of the 6 recorded|"
                                            r"domain 'a' rank 0 closed interface 'i' after its last commit at t = 5"):
        _b(Hub(), {}, steps=7)
    (tmp_path / "a.rank0.h5").unlink()           # without a's recording its sends go unchecked
    # b either polled a's closing bye in the recorded run (then it learns a finished) or did not
    with pytest.raises(CouplingError, match=r"waits for data from 'a' after the last of the 6 recorded|"
                                            r"domain 'a' rank 0 closed interface 'i' after its last commit at t = 5"):
        _b(Hub(), {}, steps=7)


@pytest.mark.mpi
def test_heat_split_recorded_then_each_domain_replayed_alone(tmp_path):
    summary = run_case("heat-1d-split", out=tmp_path / "run", quiet=True,
                       overrides=["run.record=true", "run.t_end=0.01"])
    assert summary["status"] == "ok", summary["error"]
    result = replay(tmp_path / "run", "right")
    assert result["identical"], result["differences"]
    assert "fields.h5:profile/u" in result["datasets_compared"]
    assert len(result["command"]) < 12 and ":" not in result["command"]   # one program, not an MPMD job
    # the same replay with the right domain's diffusivity changed diverges at its first send
    changed = tmp_path / "changed"
    shutil.copytree(tmp_path / "run", changed)
    case = json.loads((changed / "case.json").read_text())
    case["domains"]["right"]["params"]["D"] = 1.0 + 1e-12
    (changed / "case.json").write_text(json.dumps(case))
    result = replay(changed, "right")
    assert not result["identical"]
    assert "replay diverged: interface 'split': message 1 to 'left' rank 0 (frame, t = 9.70874e-05) differs" in result["differences"][0]


def test_compare_ignores_timings_but_not_physics(tmp_path):
    from couplet.run.replay import compare

    for name, (err, loop) in {"a": (0.5, 1.0), "b": (0.5, 2.0), "c": (0.25, 1.0)}.items():
        (tmp_path / name).mkdir()
        (tmp_path / name / "result.json").write_text(json.dumps(
            {"steps": 3, "metrics": {"err": err, "loop_s": loop, "coupling_share": loop / 4}}))
    same = compare(tmp_path / "a", tmp_path / "b")
    assert same["identical"] and same["timings_skipped"] == ["coupling_share", "loop_s"]
    other = compare(tmp_path / "a", tmp_path / "c")
    assert other["differences"] == ["result.json metric err: recorded 0.5, replayed 0.25"]
