"""Spatial samplers: properties (DESIGN section 5) and every kernel against a brute-force numpy reference."""
import numpy as np
import pytest
import scipy.sparse as sp

from couplet.interface import kernels, spatial
from couplet.interface.errors import ConfigError, SamplingError

RNG = np.random.default_rng(7)


def cloud(n, d, scale=1.0, seed=None):
    rng = RNG if seed is None else np.random.default_rng(seed)
    return rng.random((n, d)) * scale


def dist(q, x):
    return np.sqrt(((q[:, None, :] - x[None, :, :]) ** 2).sum(-1))


# ---- brute-force references: dense (m, n) weight matrices ------------------------------------

def ref_radial(q, x, r, kernel):
    d = dist(q, x)
    w = np.where(d < r, kernel(d), 0.0)
    return w / w.sum(axis=1, keepdims=True)


def ref_shepard(q, x, r):
    d = dist(q, x)
    hit = d < 1e-12 * r
    with np.errstate(divide="ignore", invalid="ignore"):
        w = np.where(d < r, (1 - d / r) ** 5 / (d / r) ** 2, 0.0)
    w = np.where(hit.any(axis=1, keepdims=True), hit * 1.0, w)
    return w / w.sum(axis=1, keepdims=True)


def sph(d, r):
    s = 3 * d / r
    return (np.maximum(3 - s, 0) ** 5 - 6 * np.maximum(2 - s, 0) ** 5 + 15 * np.maximum(1 - s, 0) ** 5)


def ref_nearest(q, x, r, k):
    d = dist(q, x)
    order = np.argsort(d, axis=1, kind="stable")[:, :k]
    dk = np.take_along_axis(d, order, axis=1)
    return np.where(dk < r, order, -1), dk


def ref_pseudo_linear(q, x, r):
    idx, dk = ref_nearest(q, x, r, 2)
    w = np.zeros((len(q), len(x)))
    for i in range(len(q)):  # reference only: a loop is fine here
        if idx[i, 1] < 0:
            w[i, idx[i, 0]] = 1.0
        else:
            d1, d2 = dk[i]
            w[i, idx[i, 0]] += d2 / (d1 + d2)
            w[i, idx[i, 1]] += d1 / (d1 + d2)
    return w


def ref_linear_fit(q, x, r):
    w = np.zeros((len(q), len(x)))
    for i in range(len(q)):
        d = np.sqrt(((x - q[i]) ** 2).sum(1))
        nb = np.flatnonzero(d < r)
        sw = np.sqrt((1 - (d[nb] / r) ** 2) ** 2)
        a = np.hstack([np.ones((len(nb), 1)), (x[nb] - q[i]) / r]) * sw[:, None]
        w[i, nb] = np.linalg.pinv(a)[0] * sw
    return w


def ref_rbf(x, q, r, phi, conservative):
    c, e = (q, x) if conservative else (x, q)
    d = x.shape[1]
    k = np.where(dist(c, c) < r, phi(dist(c, c) / r), 0.0)
    b = np.where(dist(e, c) < r, phi(dist(e, c) / r), 0.0)
    pc = np.hstack([np.ones((len(c), 1)), (c - c.mean(0)) / r])
    pe = np.hstack([np.ones((len(e), 1)), (e - c.mean(0)) / r])
    big = np.block([[k, pc], [pc.T, np.zeros((d + 1, d + 1))]])
    h = np.hstack([b, pe]) @ np.linalg.inv(big)[:, :len(c)]
    return h.T if conservative else h


def wendland_c2(q):
    return (1 - q) ** 4 * (4 * q + 1)


# ---- the samplers under test ----------------------------------------------------------------

R = 0.35
CONVEX = {
    "nearest": lambda: spatial.NearestNeighbor(R),
    "gaussian": lambda: spatial.Gaussian(R, 0.1),
    "moving_average": lambda: spatial.MovingAverage(R),
    "pseudo_linear": lambda: spatial.PseudoLinear(R),
    "shepard": lambda: spatial.Shepard(R),
    "sph_quintic": lambda: spatial.SphQuintic(R),
}
LINEAR = {
    "linear_fit": lambda: spatial.LinearFit(R),
    "rbf": lambda: spatial.RBF(0.6),
    "rbf_gauss": lambda: spatial.RBF(0.3, basis="gaussian"),  # ill-conditioned if r spans many points
}
ALL = {**CONVEX, **LINEAR}


N_D = {1: 12, 2: 80, 3: 300}  # source points per dimension in the property tests


def inner(n, d, seed=None):
    """Query points well inside the unit cube (every one has source points around it)."""
    return 0.2 + 0.6 * cloud(n, d, seed=seed)


@pytest.mark.parametrize("d", [1, 2, 3])
@pytest.mark.parametrize("name", sorted(ALL))
def test_constants_reproduced(name, d):
    x, q = cloud(N_D[d], d), inner(40, d)
    s = ALL[name]()
    np.testing.assert_allclose(s.sample(x, np.full(len(x), 2.5), q), 2.5, rtol=0, atol=1e-12)


@pytest.mark.parametrize("d", [1, 2, 3])
@pytest.mark.parametrize("name", sorted(LINEAR))
def test_linear_fields_reproduced(name, d):
    x, q = cloud(N_D[d], d), inner(40, d)
    g = np.array([1.0, -2.0, 0.5])[:d]
    s = ALL[name]()
    np.testing.assert_allclose(s.sample(x, 3.0 + x @ g, q), 3.0 + q @ g, rtol=0, atol=1e-9)


@pytest.mark.parametrize("name", sorted(ALL))
def test_permutation_invariance_and_vector_values(name):
    x, q = cloud(250, 3), inner(30, 3)
    v = np.stack([np.sin(3 * x[:, 0]), x[:, 1] ** 2, x.sum(1)], axis=1)  # [n, k]
    perm = RNG.permutation(len(x))
    s = ALL[name]()
    a = s.sample(x, v, q)
    assert a.shape == (len(q), 3)
    np.testing.assert_allclose(s.sample(x[perm], v[perm], q), a, rtol=0, atol=1e-11)
    np.testing.assert_allclose(s.sample(x, v[:, 1], q), a[:, 1], rtol=0, atol=1e-12)


@pytest.mark.parametrize("name", sorted(CONVEX))
def test_convex_samplers_bounded(name):
    x, q = cloud(300, 2), inner(50, 2)
    v = RNG.normal(size=len(x))
    op = CONVEX[name]().operator(x, q)
    assert op.min() >= 0
    out = op @ v
    assert out.min() >= v.min() - 1e-13 and out.max() <= v.max() + 1e-13


@pytest.mark.parametrize("name", ["gaussian", "moving_average", "shepard", "sph_quintic"])
@pytest.mark.parametrize("d", [1, 2, 3])
def test_radial_kernels_match_brute_force(name, d):
    x, q = cloud(200, d), cloud(40, d, scale=1.2) - 0.1
    q = q[(dist(q, x) < R).any(1)]
    refs = {"gaussian": lambda: ref_radial(q, x, R, lambda t: np.exp(-t ** 2 / (2 * 0.1 ** 2))),
            "moving_average": lambda: ref_radial(q, x, R, np.ones_like),
            "shepard": lambda: ref_shepard(q, x, R),
            "sph_quintic": lambda: ref_radial(q, x, R, lambda t: sph(t, R))}
    op = CONVEX[name]().operator(x, q)
    assert sp.issparse(op) and op.shape == (len(q), len(x))
    np.testing.assert_allclose(op.toarray(), refs[name](), rtol=0, atol=1e-13)


@pytest.mark.parametrize("d", [1, 2, 3])
def test_nearest_pseudo_linear_exact_match_brute_force(d):
    x, q = cloud(200, d), cloud(60, d, scale=1.2) - 0.1
    q = q[(dist(q, x) < R).any(1)]
    idx, _ = ref_nearest(q, x, R, 1)
    op = spatial.NearestNeighbor(R).operator(x, q)
    np.testing.assert_array_equal(op.indices, idx[:, 0])
    np.testing.assert_allclose(spatial.PseudoLinear(R).operator(x, q).toarray(), ref_pseudo_linear(q, x, R),
                               rtol=0, atol=1e-14)
    xq = x[RNG.choice(len(x), 20, replace=False)] + 1e-12  # Exact picks the coincident point
    op = spatial.Exact(1e-9).operator(x, xq)
    np.testing.assert_array_equal(op.indices, ref_nearest(xq, x, 1, 1)[0][:, 0])
    np.testing.assert_array_equal(op.data, 1.0)


def test_linear_fit_and_rbf_match_brute_force():
    x, q = cloud(150, 2), inner(25, 2)
    np.testing.assert_allclose(spatial.LinearFit(R).operator(x, q).toarray(), ref_linear_fit(q, x, R),
                               rtol=0, atol=1e-11)
    for cons in (False, True):
        op = spatial.RBF(0.5, conservative=cons).operator(x, q).toarray()
        np.testing.assert_allclose(op, ref_rbf(x, q, 0.5, wendland_c2, cons), rtol=0, atol=1e-9)


def test_pseudo_linear_exact_at_source_and_single_point():
    x = np.array([[0.0, 0.0], [1.0, 0.0], [5.0, 5.0]])
    v = np.array([1.0, 3.0, 7.0])
    s = spatial.PseudoLinear(1.5)
    np.testing.assert_allclose(s.sample(x, v, x[:2]), v[:2])
    np.testing.assert_allclose(s.sample(x, v, [[0.25, 0.0]]), [1.0 * 0.75 + 3.0 * 0.25])
    np.testing.assert_allclose(s.sample(x, v, [[5.5, 5.0]]), [7.0])  # one point in range


def test_shepard_interpolates_at_coincident_points():
    x, v = cloud(100, 3), RNG.normal(size=100)
    np.testing.assert_allclose(spatial.Shepard(0.5).sample(x, v, x[:10]), v[:10], rtol=0, atol=1e-14)


def test_linear_fit_degenerate_neighbourhoods():
    # points on a line in 2D: the linear part along the line is exact, across it taken as 0
    t = np.linspace(0, 1, 21)
    x = np.stack([t, 0.5 + 0 * t], axis=1)
    f = lambda p: 1.0 + 2.0 * p[:, 0] + 5.0 * p[:, 1]  # noqa: E731
    q = np.array([[0.3, 0.5], [0.71, 0.5], [0.5, 0.55]])
    out = spatial.LinearFit(0.2).sample(x, f(x), q)
    np.testing.assert_allclose(out, f(np.stack([q[:, 0], [0.5] * 3], 1)), atol=1e-12)
    # a plane in 3D (a coupling surface): exact for fields linear in the plane
    p = cloud(200, 2)
    x3 = np.hstack([p, np.full((200, 1), 0.3)])
    g = lambda p: 2.0 - p[:, 0] + 4.0 * p[:, 1]  # noqa: E731
    q3 = np.hstack([inner(20, 2), np.full((20, 1), 0.3)])
    np.testing.assert_allclose(spatial.LinearFit(0.3).sample(x3, g(x3), q3), g(q3), atol=1e-12)
    np.testing.assert_allclose(spatial.RBF(0.5).sample(x3, g(x3), q3), g(q3), atol=1e-9)
    # a single point in range gives its value
    np.testing.assert_allclose(spatial.LinearFit(0.1).sample([[0.0, 0.0], [1.0, 1.0]], [4.0, 9.0],
                                                             [[0.05, 0.0]]), [4.0])


def test_rbf_conservative_preserves_the_sum():
    x, q = cloud(120, 3), cloud(90, 3)
    v = RNG.random(len(x))
    for basis in ("wendland_c2", "wendland_c4", "gaussian"):
        out = spatial.RBF(0.8, basis=basis, conservative=True).sample(x, v, q)
        assert abs(out.sum() - v.sum()) < 1e-10 * v.sum()


def test_rbf_size_limit():
    with pytest.raises(ValueError, match="max_entries"):
        spatial.RBF(0.5, max_entries=100).operator(cloud(20, 2), cloud(10, 2))


@pytest.mark.parametrize("name", sorted(ALL) + ["exact"])
def test_no_data_raises_naming_the_point(name):
    s = spatial.Exact() if name == "exact" else ALL[name]()
    x = cloud(50, 2)
    good = x[:5] if name == "exact" else inner(5, 2)
    q = np.vstack([good[:3], [[7.0, -3.0]], good[3:]])
    with pytest.raises(SamplingError, match=r"query point 3 at \[7.0, -3.0\]"):
        s.operator(x, q)


@pytest.mark.parametrize("cls", [spatial.NearestNeighbor, spatial.MovingAverage, spatial.PseudoLinear,
                                 spatial.LinearFit, spatial.Shepard, spatial.SphQuintic, spatial.RBF])
@pytest.mark.parametrize("bad", [0.0, -1.0, float("nan"), float("inf")])
def test_bad_radius_raises(cls, bad):
    with pytest.raises(ValueError, match="r must be a finite number > 0"):
        cls(bad)


def test_bad_parameters_raise():
    with pytest.raises(ValueError, match="sigma"):
        spatial.Gaussian(1.0, 0.0)
    with pytest.raises(ValueError, match="tol"):
        spatial.Exact(-1.0)
    with pytest.raises(ValueError, match="basis"):
        spatial.RBF(1.0, basis="cubic")
    with pytest.raises(ValueError, match="same d"):
        spatial.MovingAverage(1.0).operator(cloud(5, 3), cloud(5, 2))
    with pytest.raises(ValueError, match="finite"):
        spatial.MovingAverage(1.0).operator(np.array([[np.nan, 0.0]]), cloud(5, 2))


def test_from_config_every_kind():
    specs = [{"kind": "exact", "tol": 1e-6}, {"kind": "nearest", "r": 1.0},
             {"kind": "gaussian", "r": 1.0, "sigma": 0.3}, {"kind": "moving_average", "r": 0.5},
             {"kind": "pseudo_linear", "r": 1.0}, {"kind": "linear_fit", "r": 1.0},
             {"kind": "shepard", "r": 1.0}, {"kind": "sph_quintic", "r": 1.0},
             {"kind": "rbf", "r": 1.0, "basis": "wendland_c4", "conservative": True}]
    assert {s["kind"] for s in specs} == set(spatial.SPATIAL)
    for spec in specs:
        s = spatial.from_config(spec)
        assert s.kind == spec["kind"] and type(s) is spatial.SPATIAL[spec["kind"]]
    with pytest.raises(ConfigError, match="did you mean 'gaussian'"):
        spatial.from_config({"kind": "gausian", "r": 1.0})
    with pytest.raises(ConfigError, match="sigma"):
        spatial.from_config({"kind": "gaussian", "r": 1.0, "sigma": -1})
    with pytest.raises(ConfigError, match="did you mean 'r'"):
        spatial.from_config({"kind": "shepard", "rr": 1.0})


def test_empty_query_and_operator_reuse():
    x = cloud(30, 3)
    op = spatial.Gaussian(0.5, 0.2).operator(x, np.zeros((0, 3)))
    assert op.shape == (0, 30)
    q = inner(10, 3)
    op = spatial.MovingAverage(0.5).operator(x, q)  # one operator, many frames
    for v in RNG.random((3, 30)):
        np.testing.assert_allclose(op @ v, spatial.MovingAverage(0.5).sample(x, v, q))


# ---- kernels against brute force, including awkward grids -----------------------------------

def grid_for(x3, h_min, per_cell):
    lo, h, nc = kernels.grid_spec(x3, h_min, per_cell)
    order, start = kernels.grid_sort(x3, lo, h, nc)
    return x3[order], order, start, lo, h, nc


@pytest.mark.parametrize("cell", [0.3, 0.5, 1.0, 3.0])
@pytest.mark.parametrize("layout", ["cube", "plane", "line", "cluster"])
def test_radius_pairs_match_brute_force(cell, layout):
    x = {"cube": cloud(300, 3), "plane": np.hstack([cloud(300, 2), np.zeros((300, 1))]),
         "line": np.hstack([cloud(300, 1), np.full((300, 2), 0.5)]),
         "cluster": np.vstack([cloud(150, 3) * 0.01, 5 + cloud(150, 3) * 0.01])}[layout]
    q = np.vstack([x[:40] + 0.05, cloud(40, 3) * 7 - 1])  # some queries far outside the grid
    r = 0.2
    srt, order, start, lo, h, nc = grid_for(x, cell * r, 1.0)
    indptr, ind, d2 = kernels.radius_pairs(q, srt, order, start, lo, h, nc, r * r, 10, kernels.D2, 0.0)
    got = sp.csr_matrix((d2 + 1.0, ind, indptr), shape=(len(q), len(x))).toarray()
    dd = dist(q, x) ** 2
    want = np.where(dd < r * r, dd + 1.0, 0.0)
    np.testing.assert_allclose(got, want, rtol=0, atol=1e-14)


@pytest.mark.parametrize("k", [1, 2, 3])
@pytest.mark.parametrize("per_cell", [0.5, 2.0, 50.0])
def test_k_nearest_matches_brute_force(k, per_cell):
    x = np.vstack([cloud(200, 3), np.hstack([cloud(100, 2) + 2, np.zeros((100, 1))])])
    q = np.vstack([cloud(60, 3) * 4 - 1, x[:10]])
    for r in (0.3, 10.0):
        srt, order, start, lo, h, nc = grid_for(x, 0.0, per_cell)
        idx, d2 = kernels.k_nearest(q, srt, order, start, lo, h, nc, k, r * r)
        ridx, rd = ref_nearest(q, x, r, k)
        np.testing.assert_array_equal(idx, ridx)
        np.testing.assert_allclose(np.where(idx >= 0, d2, 0), np.where(ridx >= 0, rd ** 2, 0), atol=1e-14)


def test_exp_kernel_accuracy():
    t = -np.linspace(0.0, 700.0, 20001)
    w = t.copy()
    kernels._exp_inplace(w, np.empty(len(w), dtype=np.int64))
    np.testing.assert_allclose(w, np.exp(t), rtol=5e-14, atol=0)


PREPARED = {"sph_quintic": spatial.SphQuintic(0.3), "gaussian": spatial.Gaussian(0.3, 0.1),
            "shepard": spatial.Shepard(0.3), "moving_average": spatial.MovingAverage(0.3),
            "nearest": spatial.NearestNeighbor(0.3), "exact": spatial.Exact(1e-9),
            "linear_fit": spatial.LinearFit(0.3), "pseudo_linear": spatial.PseudoLinear(0.3)}


@pytest.mark.parametrize("name", sorted(PREPARED))
@pytest.mark.parametrize("d", [1, 2, 3])
def test_prepared_sampler_equals_the_operator_at_moving_queries(name, d):
    # prepare(source) once, then queries that move on every call: the same values as the operator
    # (and, for the radial kernels, as the brute-force numpy weights)
    s = PREPARED[name]
    src = cloud(300 * d, d, seed=11)
    vals = np.c_[np.sin(3 * src[:, 0]), src.sum(1)]
    ev = s.prepare(src)
    refs = {"sph_quintic": lambda dd: sph(dd, 0.3), "gaussian": lambda dd: np.exp(-dd ** 2 / (2 * 0.1 ** 2)),
            "moving_average": lambda dd: np.ones_like(dd)}
    for step in range(3):
        q = src[::7] if name == "exact" else 0.2 + 0.6 * cloud(40, d, seed=step)
        got = ev(q, vals)
        np.testing.assert_allclose(got, s.operator(src, q) @ vals, rtol=1e-12, atol=1e-13)
        if name in refs:
            np.testing.assert_allclose(got, ref_radial(q, src, 0.3, refs[name]) @ vals, rtol=1e-12, atol=1e-13)
        if name == "shepard":
            np.testing.assert_allclose(got, ref_shepard(q, src, 0.3) @ vals, rtol=1e-12, atol=1e-13)
        np.testing.assert_allclose(ev(q, vals[:, 1]), got[:, 1], rtol=1e-14, atol=1e-14)   # scalar values
    with pytest.raises(SamplingError, match="no source point within the support of query point 1"):
        ev(np.vstack([src[:1], np.full((1, d), 5.0)]), vals)
