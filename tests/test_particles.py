"""The particle engine: counter-based RNG, cell-list pair loop vs brute force, images, kernels."""
import numpy as np
import pytest

from couplet.solvers.dpd import kernels as K
from couplet.solvers.particles import analysis, integrate, pairs, rng
from couplet.solvers.particles.cells import CellGrid, sort_by_cell
from couplet.solvers.particles.decomposition import DecompositionError, choose_grid
from couplet.solvers.particles.system import ParticleSystem


def random_particles(box, rho=3.0, seed=0, ntypes=2):
    g = np.random.default_rng(seed)
    box = np.asarray(box, float)
    n = int(rho * np.prod(box))
    x = g.random((n, 3)) * box
    v = g.normal(size=(n, 3))
    ids = g.permutation(n).astype(np.int64) * 7 + 3       # ids need not be contiguous
    types = g.integers(0, ntypes, n).astype(np.int32)
    return x, v, ids, types


TABLES = (np.array([[25.0, 32.0], [32.0, 18.0]]), np.array([[4.5, 3.0], [3.0, 6.0]]))


def dpd_par(key, p=1.0, rc=1.0, dt=0.04):
    a, g = TABLES
    return (key, a, g, np.sqrt(2 * g) / np.sqrt(dt), 1.0 / rc, p, rc)


def cell_forces(box, x, v, ids, types, key, periodic=(True, True, True), shear=None, t=0.0, p=1.0, rc=1.0):
    s = ParticleSystem(None, box, periodic, rc, shear_rate=shear)
    s.set_particles(x, v, ids, types)
    s.refresh(t)
    q = s.p
    acc = s.pair(K.dpd_loop, (q.vt, q.id, q.type), dpd_par(key, p, rc))
    rows = q.local_view()
    order = np.argsort(q.id[rows])
    return q.f[rows][order], acc, s


def brute(x, v, ids, types, key, box, periodic=(True, True, True), shear=None, t=0.0, p=1.0, rc=1.0):
    """All pairs over explicit images (x periodic min image; y images with the Lees-Edwards shift)."""
    box = np.asarray(box, float)
    a, g = TABLES
    n = len(x)
    f = np.zeros((n, 3))
    vir = np.zeros((3, 3))
    energy, count = 0.0, 0
    U = 0.0 if shear is None else shear * box[1]
    delta = 0.0 if shear is None else np.fmod(U * t, box[0])
    ys = (-1, 0, 1) if periodic[1] else (0,)
    for i in range(n):
        for ny in ys:
            xj = x.copy()
            vj = v.copy()
            xj[:, 1] += ny * box[1]
            xj[:, 0] += ny * delta
            vj[:, 0] += ny * U
            d = x[i] - xj
            for ax in (0, 2):
                if periodic[ax]:
                    d[:, ax] -= box[ax] * np.round(d[:, ax] / box[ax])
            r2 = (d ** 2).sum(1)
            r2[i] = np.inf
            js = np.flatnonzero(r2 < rc * rc)
            if len(js) == 0:
                continue
            vv = np.concatenate([v[i:i + 1], vj])
            fp, e = K.dpd_pair_np(np.zeros(len(js), int), js + 1, d[js], r2[js], vv,
                                  np.concatenate([ids[i:i + 1], ids]), np.concatenate([types[i:i + 1], types]),
                                  key, a, g, np.sqrt(2 * g) / np.sqrt(0.04), rc, p)
            f[i] += fp.sum(0)
            vir += 0.5 * np.einsum("pa,pb->ab", d[js], fp)
            energy += 0.5 * e.sum()
            count += len(js)
    order = np.argsort(ids)
    return f[order], vir, energy, count // 2


# ---------------------------------------------------------------- random numbers
def test_pair_random_numbers_match_numpy_and_are_symmetric():
    key = rng.step_key(7, 123)
    g = np.random.default_rng(1)
    a, b = g.integers(0, 2**31, 20000), g.integers(0, 2**31, 20000)
    u = rng.pair_uniform_array(key, a, b)
    assert np.array_equal(u, rng.pair_uniform_np(key, a, b))
    assert np.array_equal(u, rng.pair_uniform_array(key, b, a))


def test_pair_random_numbers_statistics():
    n = 200000
    i = np.arange(n) // 50
    j = i + 1 + np.arange(n) % 50              # pairs sharing particles, like a neighbour list
    u0 = rng.pair_uniform_array(rng.step_key(1, 0), i, j)
    u1 = rng.pair_uniform_array(rng.step_key(1, 1), i, j)
    v0 = rng.pair_uniform_array(rng.step_key(2, 0), i, j)
    assert abs(u0.mean()) < 5 / np.sqrt(n)
    assert abs(u0.var() - 1.0) < 0.01
    assert np.all(np.abs(u0) <= np.sqrt(3.0))
    for other in (u1, v0, np.roll(u0, 1)):       # next step, other seed, neighbouring pair
        assert abs(np.corrcoef(u0, other)[0, 1]) < 5 / np.sqrt(n)
    # the per-step keys differ in many bits
    keys = [int(rng.step_key(1, s)) for s in range(64)]
    assert len(set(keys)) == 64
    assert min(bin(keys[s] ^ keys[s + 1]).count("1") for s in range(63)) > 12


# ---------------------------------------------------------------- pair loop vs brute force
@pytest.mark.parametrize("box", [(4.0, 5.0, 6.3), (2.5, 2.2, 3.1)])
def test_cell_list_forces_equal_brute_force_periodic(box):
    x, v, ids, types = random_particles(box, seed=1)
    key = rng.step_key(3, 5)
    f, acc, _ = cell_forces(box, x, v, ids, types, key)
    fb, vir, energy, count = brute(x, v, ids, types, key, box)
    assert np.abs(f - fb).max() < 1e-10
    assert acc[pairs.NPAIRS] == count
    assert acc[pairs.ENERGY] == pytest.approx(energy, rel=1e-12)
    assert np.allclose(acc[:3], np.diag(vir), rtol=1e-11, atol=1e-9)
    assert np.allclose(acc[[pairs.VXY, pairs.VXZ, pairs.VYZ]], vir[[0, 0, 1], [1, 2, 2]], rtol=1e-10, atol=1e-9)
    assert np.abs(f.sum(0)).max() < 1e-10       # Newton's third law


@pytest.mark.parametrize("p", [0.5, 0.25, 2.0])
def test_weight_exponents(p):
    box = (3.0, 3.0, 3.0)
    x, v, ids, types = random_particles(box, seed=2)
    key = rng.step_key(1, 1)
    f, _, _ = cell_forces(box, x, v, ids, types, key, p=p)
    fb, *_ = brute(x, v, ids, types, key, box, p=p)
    assert np.abs(f - fb).max() < 1e-10


def test_lees_edwards_images_equal_brute_force():
    box = (4.0, 3.0, 3.5)
    x, v, ids, types = random_particles(box, seed=3)
    key = rng.step_key(1, 9)
    for shear, t in ((0.0, 0.0), (0.7, 1.3), (-1.1, 5.2)):
        f, acc, s = cell_forces(box, x, v, ids, types, key, shear=shear, t=t)
        assert s.p.n > s.p.n_local                       # the gradient axis uses ghost images
        fb, vir, energy, count = brute(x, v, ids, types, key, box, shear=shear, t=t)
        assert np.abs(f - fb).max() < 1e-10
        assert acc[pairs.ENERGY] == pytest.approx(energy, rel=1e-12)
        assert np.allclose(acc[:3], np.diag(vir), rtol=1e-10, atol=1e-9)


def test_non_periodic_axis_has_no_images():
    box = (3.0, 4.0, 3.0)
    x, v, ids, types = random_particles(box, seed=4)
    key = rng.step_key(1, 2)
    f, acc, s = cell_forces(box, x, v, ids, types, key, periodic=(True, False, True))
    assert s.p.n == s.p.n_local
    fb, vir, energy, count = brute(x, v, ids, types, key, box, periodic=(True, False, True))
    assert np.abs(f - fb).max() < 1e-10
    assert acc[pairs.NPAIRS] == count


def test_result_does_not_depend_on_particle_order():
    box = (4.0, 4.0, 4.0)
    x, v, ids, types = random_particles(box, seed=5)
    key = rng.step_key(1, 3)
    f1, acc1, _ = cell_forces(box, x, v, ids, types, key)
    perm = np.random.default_rng(0).permutation(len(x))
    f2, acc2, _ = cell_forces(box, x[perm], v[perm], ids[perm], types[perm], key)
    assert np.array_equal(f1, f2)                 # sorting by cell and z makes the order canonical
    assert np.array_equal(acc1, acc2)


def test_stencil_visits_each_neighbour_cell_pair_once():
    for ncell, wrap in (((3, 4, 5), (1, 1, 1)), ((2, 2, 2), (1, 1, 1)), ((4, 3, 3), (0, 1, 0))):
        lo = np.zeros(3)
        hi = np.array(ncell, float)
        g = CellGrid.build(lo, hi, 1.0, [0] * 3, [0] * 3, wrap, hi)
        seen = {}
        for h in range(g.n_cells):
            for s in range(g.seg_ptr[h], g.seg_ptr[h + 1]):
                for c in range(g.seg_c0[s], g.seg_c1[s] + 1):
                    pair = (min(h, c), max(h, c), tuple(np.sign(g.seg_shift[s]) * (1 if h <= c else -1)))
                    seen[pair] = seen.get(pair, 0) + 1
        assert max(seen.values()) == 1
        n_expected = 0
        cells = np.array(np.unravel_index(np.arange(g.n_cells), ncell)).T
        for a in range(g.n_cells):
            for b in range(a, g.n_cells):
                d = cells[b] - cells[a]
                images = 1
                for ax in range(3):
                    opts = [d[ax] + k * ncell[ax] for k in ((-1, 0, 1) if wrap[ax] else (0,))]
                    images *= sum(abs(o) <= 1 for o in opts)
                n_expected += images if a != b else (images + 1) // 2
        assert len(seen) == n_expected


@pytest.mark.parametrize("periodic, shear, n_passes", [((True, True, True), 0.3, 2), ((True, False, True), None, 1)])
def test_interior_then_rest_equals_one_pass(periodic, shear, n_passes):
    """refresh_pairs (interior pairs first, then the rest once the ghosts are in; Lees-Edwards
    gives one rank ghosts) visits the same pairs as refresh + pair, ends in the same particle
    order, and gives the same forces; without ghosts it is one pass. So do the pairs with a
    ghost and then the others (Newton mode's order)."""
    box = (6.0, 7.0, 5.0)
    x, v, ids, types = random_particles(box, seed=9)
    key = rng.step_key(2, 4)
    f1, acc1, s1 = cell_forces(box, x, v, ids, types, key, periodic=periodic, shear=shear, t=0.9)
    s2 = ParticleSystem(None, box, periodic, 1.0, shear_rate=shear)
    assert s2.grid.split == (n_passes == 2) and 0 < s2.grid.n_interior <= s2.grid.n_local_cells
    s2.set_particles(x, v, ids, types)
    q, acc2, passes = s2.p, np.zeros(pairs.N_ACC), []

    def pair_pass(grid_args):
        passes.append(len(grid_args[1]))
        K.dpd_loop(*grid_args, q.x, q.wlocal, 1.0, (q.vt, q.id, q.type), dpd_par(key), q.f, acc2, np.zeros((1, 6)))

    s2.refresh_pairs(0.9, pair_pass)
    assert len(passes) == n_passes
    assert np.array_equal(s1.p.id[: s1.p.n], q.id[: q.n]) and np.array_equal(s1.cell_start, s2.cell_start)
    rows = q.local_view()
    assert np.array_equal(np.arange(q.n)[rows], np.arange(q.n_local))      # own rows come first
    f2 = q.f[rows][np.argsort(q.id[rows])]
    assert acc2[pairs.NPAIRS] == acc1[pairs.NPAIRS] > 0
    assert np.abs(f2 - f1).max() < 1e-12 and np.allclose(acc2, acc1, rtol=1e-12, atol=1e-9)
    q.f[: q.n] = 0.0
    acc2[:] = 0.0
    for part in ("ghost", "local"):
        pair_pass(pairs.pair_loop_args(s2.grid, s2.cell_start, part))
    f3 = q.f[rows][np.argsort(q.id[rows])]
    assert acc2[pairs.NPAIRS] == acc1[pairs.NPAIRS] and np.abs(f3 - f1).max() < 1e-12


def test_sort_by_cell_is_a_canonical_permutation():
    g = np.random.default_rng(0)
    keys = g.integers(0, 10, 500)
    z = g.random(500)
    order, start = sort_by_cell(keys, z, 10)
    assert np.array_equal(np.sort(order), np.arange(500))
    assert np.all(np.diff(keys[order]) >= 0)
    for c in range(10):
        zc = z[order[start[c]:start[c + 1]]]
        assert np.all(np.diff(zc) > 0)


# ---------------------------------------------------------------- pieces
def test_kick_drift_matches_numpy():
    g = np.random.default_rng(0)
    n = 50
    x, v, f = g.random((n, 3)), g.normal(size=(n, 3)), g.normal(size=(n, 3))
    types = g.integers(0, 2, n).astype(np.int32)
    mobile = np.array([True, False])
    vt = np.zeros((n, 3))
    x1, v1 = x.copy(), v.copy()
    integrate.kick_drift(x1, v1, f, vt, n, 0.1, 0.5, 0.65, mobile, types, True)
    m = mobile[types][:, None]
    vh = np.where(m, v + 0.5 * 0.1 * 0.5 * f, v)
    assert np.allclose(v1, vh) and np.allclose(x1, x + 0.1 * vh)
    assert np.allclose(vt, np.where(m, vh + 0.15 * 0.1 * 0.5 * f, vh))


def test_block_average_error_of_independent_samples():
    g = np.random.default_rng(1)
    mean, err = analysis.block_average(g.normal(3.0, 2.0, 10000), 10)
    assert abs(mean - 3.0) < 4 * 0.02 and 0.01 < err < 0.04


def test_rdf_of_an_ideal_gas_is_one():
    g = np.random.default_rng(2)
    rdf = analysis.RDF(2.0, 20)
    for _ in range(3):
        rdf.add(g.random((3000, 3)) * 10.0, (10.0, 10.0, 10.0))
    assert np.allclose(rdf.g[5:], 1.0, atol=0.05)


def test_rdf_of_a_thinned_configuration_keeps_its_structure():
    """A jittered cubic lattice (N = 13,824, peaks at 1, sqrt 2, sqrt 3): g(r) from about 4,000 of its
    rows equals the full count's within the noise of that sample (measured 5.5 % at most); a box
    under the limit is counted whole."""
    g = np.random.default_rng(7)
    m = 24
    x = np.stack(np.meshgrid(*[np.arange(m)] * 3, indexing="ij"), -1).reshape(-1, 3) + 0.5
    x = x + g.normal(0.0, 0.08, x.shape)
    full, thin = analysis.RDF(2.0, 20), analysis.RDF(2.0, 20, max_particles=4000)
    full.add(x, (m, m, m))
    thin.add(x, (m, m, m))
    assert thin.norm / full.norm == pytest.approx((4000 / len(x)) ** 2, rel=0.1)     # about 4,000 rows kept
    big = full.g > 0.5
    np.testing.assert_allclose(thin.g[big], full.g[big], rtol=0.1)
    whole = analysis.RDF(2.0, 20, max_particles=len(x))
    whole.add(x, (m, m, m))
    np.testing.assert_array_equal(whole.counts, full.counts)


def _rdf_brute_force(x, box, edges):
    """Every pair i < j, minimum image by numpy.round, numpy.histogram: the reference counts."""
    box = np.asarray(box, float)
    rmax = min(edges[-1], 0.5 * box.min() - 1e-9)
    x = np.mod(x, box)
    i, j = np.triu_indices(len(x), 1)
    d = x[i] - x[j]
    d -= box * np.round(d / box)
    r = np.sqrt((d ** 2).sum(1))
    return 2.0 * np.histogram(r[r <= rmax], edges)[0]


@pytest.mark.parametrize("n, box, rmax, bins", [
    (1500, (10.0, 11.0, 12.0), 2.0, 40),     # every axis gridded (strip shifts)
    (600, (7.0, 8.0, 9.0), 3.0, 30),         # x too short for 5 cells: rint on that axis
    (300, (4.0, 5.0, 6.0), 3.0, 25),         # rmax cut to half the shortest side
    (300, (30.0, 30.0, 30.0), 3.0, 30),      # a dilute box: fewer, wider cells than rmax / 2 (capped at ~8 N)
])
def test_rdf_counts_equal_the_brute_force_pairs(n, box, rmax, bins):
    g = np.random.default_rng(n)
    x = g.random((n, 3)) * box * 1.2 - 0.1 * np.asarray(box)      # some outside the box: wrapped
    x[:20] = np.floor(x[:20] * 4) / 4                           # exact ties on bin edges and cell faces
    rdf = analysis.RDF(rmax, bins)
    rdf.add(x, box)
    np.testing.assert_array_equal(rdf.counts, _rdf_brute_force(x, box, rdf.edges))


def test_profile_sums_equal_the_bincount_reference():
    g = np.random.default_rng(5)
    x, v, w = g.random((3000, 3)) * 10.0, g.normal(size=(3000, 3)), g.normal(size=(3000, 6))
    prof = analysis.Profiles(1, 8.0, 16, 100.0, 1.0, lo=1.0)
    prof.add(x, v, w)
    prof.add(x, v)                                           # no virial: its rows stay as they were
    k = np.floor((x[:, 1] - 1.0) / 8.0 * 16).astype(np.int64)
    keep = (k >= 0) & (k < 16)
    k, v, w = k[keep], v[keep], w[keep]
    ref = [np.bincount(k, minlength=16)] + [np.bincount(k, v[:, d], minlength=16) for d in range(3)]
    ref += [np.bincount(k, v[:, a] * v[:, b], minlength=16) for a, b in analysis.Profiles.PAIRS]
    np.testing.assert_array_equal(prof.sums[:10], 2 * np.array(ref, float))
    vir = [np.bincount(k, w[:, c], minlength=16) for c in range(6)]
    np.testing.assert_array_equal(prof.sums[10:], np.array(vir))
    assert prof.samples == 2


def test_processor_grid_rejects_bricks_thinner_than_two_cutoffs():
    assert choose_grid(2, (10.0, 10.0, 20.0), 1.0) == (1, 1, 2)
    assert choose_grid(4, (10.0, 10.0, 10.0), 1.0, lees_edwards=True)[0] == 1
    with pytest.raises(DecompositionError, match="box"):
        choose_grid(2, (3.0, 3.0, 3.0), 1.0)


def test_per_particle_virial_adds_up_to_the_total():
    box = (4.0, 3.0, 3.5)
    x, v, ids, types = random_particles(box, seed=6)
    loop = pairs.make_pair_loop(K.dpd_pair, per_particle=True)
    for shear in (None, 0.3):
        s = ParticleSystem(None, box, (True,) * 3, 1.0, shear_rate=shear)
        s.set_particles(x, v, ids, types)
        s.refresh(0.7)
        q = s.p
        pvir = np.zeros((q.n, 6))
        acc = s.pair(loop, (q.vt, q.id, q.type), dpd_par(rng.step_key(2, 2)), pvir=pvir)
        rows = q.local_view()
        total = pvir[rows].sum(0)
        assert np.allclose(total, acc[[pairs.VXX, pairs.VYY, pairs.VZZ, pairs.VXY, pairs.VXZ, pairs.VYZ]],
                           rtol=1e-10, atol=1e-9)


def test_remove_keeps_every_array_of_the_other_rows_together():
    from couplet.solvers.particles.state import Particles

    n = 10
    x = np.arange(3.0 * n).reshape(n, 3)
    p = Particles(4, separate_vt=True)
    p.set_local(x, -x, np.arange(n), np.arange(n) % 3)
    p.vt_store[:n] = 2 * x
    p.f[:n] = 3 * x
    p.remove(np.array([1, 4, 8, 9]))         # holes below the tail, and tail rows that go
    keep = np.array([0, 2, 3, 5, 6, 7])
    assert p.n == p.n_local == len(keep)
    rows = np.argsort(p.id[: p.n])
    assert np.array_equal(p.id[rows], keep) and np.array_equal(p.type[rows], keep % 3)
    for arr, scale in ((p.x, 1), (p.v, -1), (p.vt_store, 2), (p.f, 3)):
        assert np.array_equal(arr[rows], scale * x[keep])
    assert np.all(p.wlocal[: p.n] == 1.0)
