"""The Uniface protocol over the in-process transport (twin of tests/mpi/test_transport.py)."""
import threading

import numpy as np
import pytest

from couplet.interface import (Box, CouplingTimeout, Hub, PeerFinished, SamplingError, Uniface, create_unifaces,
                               spatial, temporal)


def run_domains(*targets, timeout=20):
    """Run each target(rank-args) in its own thread; re-raise the first failure."""
    errors, threads = [], []

    def wrap(fn, args):
        try:
            fn(*args)
        except BaseException as exc:  # collected and re-raised in the test thread
            errors.append(exc)

    for fn, args in targets:
        threads.append(threading.Thread(target=wrap, args=(fn, args)))
        threads[-1].start()
    for th in threads:
        th.join(timeout)
        assert not th.is_alive(), "a domain thread hung"
    if errors:
        raise errors[0]


def linear(x, t=0.0):
    return x @ np.arange(1.0, x.shape[1] + 1) + 2.0 * t


def test_push_commit_fetch_exact_and_nearest():
    hub, got = Hub(), {}
    pts = np.linspace(0, 1, 11)[:, None]

    def left():
        u = Uniface("inproc://left/x", dim=1, hub=hub)
        for k in range(3):
            u.push("u", pts, linear(pts, k))
            u.commit(float(k))
        got["right_value"] = u.fetch("v", [[0.5]], 1.0, spatial.Exact(), temporal.Exact())
        u.close()

    def right():
        u = Uniface("inproc://right/x", dim=1, hub=hub)
        u.push("v", [0.5], 7.0)
        u.commit(1.0)
        got["exact"] = u.fetch("u", pts[3:5], 2.0, spatial.Exact(), temporal.Exact())
        got["nearest"] = u.fetch("u", [[0.31]], 2.0, spatial.NearestNeighbor(0.06), temporal.Exact())
        got["points"] = u.fetch_points("u", 1.0)
        got["values"] = u.fetch_values("u", 1.0)
        u.close()

    run_domains((left, ()), (right, ()))
    assert got["right_value"].tolist() == [7.0]
    np.testing.assert_allclose(got["exact"], linear(pts[3:5], 2.0), rtol=0, atol=1e-15)
    np.testing.assert_allclose(got["nearest"], linear(pts[3:4], 2.0), atol=1e-15)
    np.testing.assert_array_equal(got["points"], pts)
    np.testing.assert_allclose(got["values"], linear(pts, 1.0))


def test_temporal_mean_and_linear_through_fetch():
    hub, got = Hub(), {}
    pts = np.zeros((1, 2))

    def sender():
        u = Uniface("inproc://a/x", dim=2, hub=hub)
        for k in range(5):
            u.push("f", pts, [float(k) ** 2])   # values 0, 1, 4, 9, 16 at t = 0..4
            u.commit(float(k))
        u.close()

    def receiver():
        u = Uniface("inproc://b/x", dim=2, hub=hub)
        ex = spatial.Exact()
        got["mean"] = u.fetch("f", pts, 3.0, ex, temporal.Mean(2.0, 0.0))        # frames 1, 4, 9
        got["linear"] = u.fetch("f", pts, 2.25, ex, temporal.Linear())          # between 4 and 9
        got["sum"] = u.fetch("f", pts, 4.0, ex, temporal.Sum(4.0, 0.0))
        u.close()

    run_domains((sender, ()), (receiver, ()))
    assert got["mean"][0] == pytest.approx(14.0 / 3.0)
    assert got["linear"][0] == pytest.approx(4.0 + 0.25 * 5.0)
    assert got["sum"][0] == pytest.approx(30.0)


def test_many_to_many_with_spans_sends_only_where_spans_meet():
    """2 + 2 ranks on slabs: each rank needs (and gets) data from one peer rank only."""
    hub, results = Hub(), {}

    def domain(name, peer, rank):
        u = create_unifaces(name, ["slab"], dim=3, hub=hub, rank=rank, size=2, timeout=10)["slab"]
        rng = np.random.default_rng(rank + 10 * len(name))
        pts = np.c_[rank + 0.05 + 0.9 * rng.random(200), rng.random(200), rng.random(200)]
        box = Box((rank, 0, 0), (rank + 0.99, 1, 1))
        u.announce_send_span(0, 100, box)
        u.announce_recv_span(0, 100, box)
        err = 0.0
        for step in range(4):
            u.push(name, pts, linear(pts, step))
            u.commit(float(step))
            got = u.fetch(peer, pts, float(step), spatial.LinearFit(0.5), temporal.Exact())
            err = max(err, np.max(np.abs(got - linear(pts, step))))
        results[(name, rank)] = (err, u.frames_sent)
        u.close()

    run_domains(*[(domain, (n, p, r)) for n, p in (("a", "b"), ("b", "a")) for r in (0, 1)])
    for (name, rank), (err, sent) in results.items():
        assert err < 1e-12
        assert sent <= 4 + 1   # one frame per commit (the first may go out before the spans arrive)


def test_points_sent_once_and_operator_reused():
    hub, calls = Hub(), []

    class Counting(spatial.NearestNeighbor):
        def operator(self, source, query):
            calls.append(len(source))
            return super().operator(source, query)

    pts = np.random.default_rng(0).random((50, 3))

    def sender():
        u = Uniface("inproc://a/x", dim=3, hub=hub)
        for k in range(6):
            u.push("f", pts, linear(pts, k))
            u.commit(float(k))
        u.close()

    def receiver():
        u = Uniface("inproc://b/x", dim=3, hub=hub)
        sampler = Counting(0.5)
        out = u.fetch("f", pts, 5.0, sampler, temporal.Mean(5.0, 0.0))
        np.testing.assert_allclose(out, linear(pts, 2.5), atol=1e-12)
        u.fetch("f", pts, 4.0, sampler, temporal.Exact())
        u.close()

    run_domains((sender, ()), (receiver, ()))
    assert calls == [50]   # six frames, two fetches: one neighbour search


def send_one_frame(hub, src, vals, uri="inproc://a/x", dim=2, linger=0.0):
    """One domain of an interface (uri): field f = vals at the points src, one commit at t = 0, then
    `linger` seconds alive but silent before it closes."""
    u = Uniface(uri, dim=dim, hub=hub)
    u.push("f", src, vals)
    u.commit(0.0)
    threading.Event().wait(linger)
    u.close()


def test_timeout_names_interface_field_time_and_last_commit():
    hub = Hub()

    def waiting():
        u = Uniface("inproc://loud/link", dim=1, hub=hub, timeout=0.3)
        with pytest.raises(CouplingTimeout) as info:
            u.fetch("f", [0.0], 2.0, spatial.Exact(), temporal.Exact())
        msg = str(info.value)
        assert "'link'" in msg and "'f'" in msg and "t >= 2" in msg and "'quiet'" in msg and "rank 0: 0" in msg
        u.close()

    run_domains((send_one_frame, (hub, [0.0], 1.0, "inproc://quiet/link", 1, 1.0)), (waiting, ()))


def test_peer_that_closed_is_reported_without_waiting_for_the_timeout():
    hub = Hub()

    def late():
        u = Uniface("inproc://late/link", dim=1, hub=hub, timeout=30)
        with pytest.raises(PeerFinished, match="will never commit"):
            u.fetch("f", [0.0], 1.0, spatial.Exact(), temporal.Exact())
        u.close()

    run_domains((send_one_frame, (hub, [0.0], 1.0, "inproc://early/link", 1)), (late, ()), timeout=10)


@pytest.fixture
def pair():
    hub, out = Hub(), {}
    th = threading.Thread(target=lambda: out.setdefault("b", Uniface("inproc://b/x", dim=2, hub=hub)))
    th.start()
    a = Uniface("inproc://a/x", dim=2, hub=hub)
    th.join()
    return a, out["b"]


def test_bad_arguments_raise_value_errors(pair):
    a, b = pair
    with pytest.raises(ValueError, match=r"shape \(N, 2\)"):
        a.push("f", np.zeros((3, 3)), np.zeros(3))
    with pytest.raises(ValueError, match="match 3 points"):
        a.push("f", np.zeros((3, 2)), np.zeros(4))
    with pytest.raises(ValueError, match="NaN or inf"):
        a.push("f", np.zeros((2, 2)), [1.0, np.nan])
    with pytest.raises(ValueError, match="NaN or inf"):
        a.push("f", [[np.inf, 0.0]], [1.0])
    a.push("f", np.zeros((1, 2)), [1.0])
    a.commit(1.0)
    with pytest.raises(ValueError, match="later than the last commit"):
        a.commit(0.5)
    with pytest.raises(ValueError, match="r must be a finite number > 0"):
        spatial.Gaussian(0.0, 1.0)
    with pytest.raises(ValueError, match="unknown field 'g'"):
        b.fetch("g", np.zeros((1, 2)), 1.0, spatial.Exact(), temporal.Exact())
    with pytest.raises(ValueError, match="uri must look like"):
        Uniface("tcp://a/x", hub=Hub())


def test_sampler_without_data_raises_naming_the_point(pair):
    a, b = pair
    a.push("f", np.zeros((1, 2)), [1.0])
    a.commit(0.0)
    with pytest.raises(SamplingError, match=r"query point 1 at \[5.0, 5.0\]"):
        b.fetch("f", [[0.0, 0.0], [5.0, 5.0]], 0.0, spatial.NearestNeighbor(1.0), temporal.Exact())


def test_forget_and_memory(pair):
    a, b = pair
    for k in range(5):
        a.push("f", np.zeros((1, 2)), [float(k)])
        a.commit(float(k))
    b.barrier(4.0)
    b.set_memory(3)
    assert b.fetch("f", np.zeros((1, 2)), 4.0, spatial.Exact(), temporal.Mean(10, 0))[0] == pytest.approx(3.0)
    b.forget(3.0)
    with pytest.raises(SamplingError):
        b.fetch("f", np.zeros((1, 2)), 3.0, spatial.Exact(), temporal.Exact())
    assert b.fetch("f", np.zeros((1, 2)), 4.0, spatial.Exact(), temporal.Exact())[0] == 4.0


def test_vector_values_keep_their_columns(pair):
    a, b = pair
    pts = np.array([[0.0, 0.0], [1.0, 0.0]])
    a.push("v", pts, np.array([[1.0, 2.0], [3.0, 4.0]]))
    a.commit(0.0)
    out = b.fetch("v", pts[::-1], 0.0, spatial.Exact(), temporal.Exact())
    assert out.tolist() == [[3.0, 4.0], [1.0, 2.0]]


def test_forecast_lets_exact_fetches_through_but_linear_waits_for_the_next_frame():
    hub, got = Hub(), {}
    pts = np.zeros((1, 1))

    def sender():
        u = Uniface("inproc://a/x", dim=1, hub=hub)
        u.push("f", pts, [0.0])
        u.commit(0.0)
        u.forecast(1.0)              # no frame before t = 1
        threading.Event().wait(0.3)
        u.push("f", pts, [10.0])
        u.commit(1.0)
        u.close()

    def receiver():
        u = Uniface("inproc://b/x", dim=1, hub=hub)
        u.barrier(0.0)
        got["linear"] = u.fetch("f", pts, 0.25, spatial.Exact(), temporal.Linear())   # waits for t = 1
        u.close()

    run_domains((sender, ()), (receiver, ()))
    assert got["linear"][0] == pytest.approx(2.5)


def test_operator_cache_keeps_one_entry_per_sampler():
    # a new sampler each fetch searches anew (prepared once); the kept one is prepared at its first
    # fetch and gets its operator when the query comes back for the next frame: two searches in all
    hub, calls = Hub(), []

    class Counting(spatial.NearestNeighbor):
        def operator(self, source, query):
            calls.append(self)
            return super().operator(source, query)

        def prepare(self, source):
            calls.append(self)
            return super().prepare(source)

    pts = np.random.default_rng(1).random((20, 2))

    def sender():
        u = Uniface("inproc://a/x", dim=2, hub=hub)
        for k in range(4):
            u.push("f", pts, np.full(20, float(k)))
            u.commit(float(k))
        u.close()

    kept = Counting(0.5)

    def receiver():
        u = Uniface("inproc://b/x", dim=2, hub=hub)
        for k in range(4):
            u.fetch("f", pts, float(k), Counting(0.5), temporal.Exact())   # a new sampler: a new search
            assert u.fetch("f", pts, float(k), kept, temporal.Exact())[0] == k
        u.close()

    run_domains((sender, ()), (receiver, ()))
    assert calls.count(kept) == 2 and len(calls) == 4 + 2


def test_moving_query_points_go_through_the_prepared_sampler():
    # one frame, fetched at query points that move every call: no operator is built, the sampler is
    # prepared once, and every answer equals the operator's on the raw frame
    hub, ops, preps = Hub(), [], []

    class Counting(spatial.SphQuintic):
        def operator(self, source, query):
            ops.append(len(query))
            return super().operator(source, query)

        def prepare(self, source):
            preps.append(len(source))
            return super().prepare(source)

    src = np.random.default_rng(2).random((400, 2))
    vals = np.c_[np.sin(3 * src[:, 0]), src[:, 1]]

    def receiver():
        u = Uniface("inproc://b/x", dim=2, hub=hub)
        sampler, rng = Counting(0.2), np.random.default_rng(3)
        for _ in range(5):
            q = 0.2 + 0.6 * rng.random((30, 2))
            got = u.fetch("f", q, 0.0, sampler, temporal.Exact())
            again = u.fetch("f", q, 0.0, sampler, temporal.Exact())     # the same points: kept values
            ref = spatial.SphQuintic(0.2).operator(src, q) @ vals
            np.testing.assert_allclose(got, ref, rtol=1e-12, atol=1e-14)
            np.testing.assert_array_equal(again, got)
        u.close()

    run_domains((send_one_frame, (hub, src, vals)), (receiver, ()))
    assert ops == [] and preps == [400]


def test_hold_and_extrapolate_read_the_frames_up_to_the_own_last_commit():
    # both sides exchange at t = 0, 1, 2; the peer has run ahead and committed t = 3 too, but a fetch
    # between 2 and 3 reads the frames of 1 and 2 only, whatever has arrived: v = 10 + 3 t
    hub, got = Hub(), {}
    pts = np.array([[0.0, 0.0], [1.0, 0.0]])

    def ahead():
        u = Uniface("inproc://a/x", dim=2, hub=hub)
        for k in range(4):
            u.push("v", pts, np.full(2, 10.0 + 3.0 * k))
            u.commit(float(k))
        u.close()

    def behind():
        u = Uniface("inproc://b/x", dim=2, hub=hub)
        for k in range(3):
            u.commit(float(k))
        u.barrier(3.0)                                    # the frame of t = 3 has arrived
        ex = spatial.Exact()
        got["hold"] = u.fetch("v", pts, 2.5, ex, temporal.Hold())
        got["extrapolate"] = u.fetch("v", pts, 2.5, ex, temporal.Extrapolate())
        got["at_3"] = u.fetch("v", pts, 3.0, ex, temporal.Extrapolate())
        u.close()

    run_domains((ahead, ()), (behind, ()))
    np.testing.assert_array_equal(got["hold"], [16.0, 16.0])
    np.testing.assert_allclose(got["extrapolate"], [17.5, 17.5], rtol=1e-15)
    np.testing.assert_allclose(got["at_3"], [19.0, 19.0], rtol=1e-15)   # extrapolated, not the frame of 3


def test_periodic_box_samples_across_the_faces():
    # a field periodic in x on [0, 2): the Gaussian average near the faces uses the images of the
    # points near the opposite face, as the brute-force sum over explicit images does
    hub, got = Hub(), {}
    rng = np.random.default_rng(4)
    src = rng.random((3000, 2)) * [2.0, 1.0]
    vals = np.sin(np.pi * src[:, 0])
    query = np.array([[0.01, 0.5], [1.99, 0.4], [1.0, 0.5], [0.05, 0.02]])
    r, sigma = 0.2, 0.07

    def receiver():
        u = Uniface("inproc://b/x", dim=2, hub=hub)
        u.set_periodic((0.0, 0.0), (2.0, 1.0), (True, False))
        sampler = spatial.Gaussian(r, sigma)
        got["fixed"] = u.fetch("f", query, 0.0, sampler, temporal.Exact())
        got["moved"] = u.fetch("f", query + [0.005, 0.0], 0.0, sampler, temporal.Exact())
        with pytest.raises(ValueError, match="dimension 3, expected 2"):
            u.set_periodic((0, 0, 0), (1, 1, 1), (True, True, True))
        u.close()

    run_domains((send_one_frame, (hub, src, vals)), (receiver, ()))
    images = np.concatenate([src, src + [2.0, 0.0], src - [2.0, 0.0]])
    for q, out in ((query, got["fixed"]), (query + [0.005, 0.0], got["moved"])):
        d2 = ((q[:, None, :] - images[None, :, :]) ** 2).sum(-1)
        w = np.where(d2 < r * r, np.exp(-d2 / (2 * sigma ** 2)), 0.0)
        np.testing.assert_allclose(out, (w @ np.tile(vals, 3)) / w.sum(1), rtol=1e-12)
    one_sided = spatial.Gaussian(r, sigma).operator(src, query[:2]) @ vals     # without the images
    assert np.all(np.abs(got["fixed"][:2]) < 0.1) and np.all(np.abs(one_sided) > 0.15)   # sin(pi x) ~ 0 at x = 0


def test_commit_iterations_and_fetch_by_iteration():
    # an implicit window repeated: (t, iteration) stamps, fetched by iteration; next_commit tells the
    # receiver whether the peer repeats the window or has moved on; (t, iteration) must increase
    hub, got = Hub(), {}
    pts = np.zeros((1, 1))

    def sender():
        u = Uniface("inproc://a/x", dim=1, hub=hub)
        for t, k in ((0.5, 1), (0.5, 2), (0.5, 3), (1.0, 1)):
            u.push("g", pts, [10 * t + k])
            u.commit(t, iteration=k)
        with pytest.raises(ValueError, match=r"time 1 iteration 1 must be later than the last commit 1 iteration 1"):
            u.commit(1.0, iteration=1)
        with pytest.raises(ValueError, match="iteration must be an integer >= 0"):
            u.commit(2.0, iteration=-1)
        u.close()

    def receiver():
        u = Uniface("inproc://b/x", dim=1, hub=hub)
        ex, sp = temporal.Exact(), spatial.Exact()
        got["next"] = [u.next_commit(0.0), u.next_commit(0.5, 1), u.next_commit(0.5, 3)]
        got["values"] = [u.fetch("g", pts, t, sp, ex, iteration=k)[0] for t, k in ((0.5, 2), (0.5, 3), (1.0, 1))]
        got["raw"] = u.fetch_values("g", 0.5, iteration=1)[0]
        u.close()

    run_domains((sender, ()), (receiver, ()))
    assert got["next"] == [(0.5, 1), (0.5, 2), (1.0, 1)]
    assert got["values"] == [7.0, 8.0, 11.0] and got["raw"] == 6.0
