"""Multi-resolution SPH: regions, insertion points, constrained layers, exact mass accounting, stability."""
import h5py
import numpy as np
import pytest

from couplet.run.case import from_dict, load_case
from couplet.interface.errors import ConfigError
from couplet.run.twin import run_inprocess
from couplet.solvers.sph.geometry import Region


def test_region_distance_and_insertion_points():
    # a band with two open faces in a periodic box, and the complementary region with a hole
    band = Region([0.0, 0.2], [1.0, 0.8], [0, 0], [1.0, 1.0], [True, True], buffer=0.1)
    assert band.open == [(1, -1), (1, +1)]
    np.testing.assert_allclose(band.phi(np.array([[0.3, 0.25], [0.3, 0.5], [0.3, 0.85]])), [0.05, 0.3, -0.05])
    pts, nrm, seg = band.insertion_points((0.1, 0.1))
    assert len(pts) == 20 and np.allclose(seg, 0.1)
    assert np.allclose(nrm[pts[:, 1] < 0.5], [0, 1]) and np.allclose(nrm[pts[:, 1] > 0.5], [0, -1])
    outer = Region([0, 0], [1, 1], [0, 0], [1, 1], [True, True], hole=([0, 0.4], [1, 0.6]), buffer=0.1)
    np.testing.assert_allclose(outer.phi(np.array([[0.5, 0.35], [0.5, 0.95], [0.5, 0.5]])), [0.05, 0.35, -0.1])
    pts, nrm, _ = outer.insertion_points(0.1)      # the hole spans periodic x: only its y faces
    assert len(pts) == 20 and set(np.round(pts[:, 1], 9)) == {0.4, 0.6}
    assert np.allclose(nrm[pts[:, 1] < 0.5], [0, -1])
    np.testing.assert_allclose(band.normal(np.array([[0.3, 0.25], [0.3, 0.75]])), [[0, 1], [0, -1]])
    np.testing.assert_allclose(outer.normal(np.array([[0.5, 0.35], [0.5, 0.65]])), [[0, -1], [0, 1]])
    box_hole = Region([0, 0], [2, 1], [0, 0], [2, 1], [True, False], hole=([0.8, 0.3], [1.2, 0.7]))
    q = np.array([[1.0, 0.25], [1.3, 0.8], [0.7, 0.5], [0.82, 0.5]])
    h = 1e-7                                   # the normal is the gradient of phi
    grad = np.stack([(box_hole.phi(q + h * e) - box_hole.phi(q - h * e)) / (2 * h) for e in np.eye(2)], 1)
    np.testing.assert_allclose(box_hole.normal(q), grad, atol=1e-6)
    pts, nrm, _ = box_hole.insertion_points(0.1)
    assert len(pts) == 16 and np.allclose(box_hole.phi(pts), 0.0, atol=1e-12)
    assert np.allclose(box_hole.phi(np.array([[1.0, 0.5], [1.3, 0.8]])), [-0.2, np.hypot(0.1, 0.1)])


def test_numba_classification_equals_region_phi():
    # the per-step kernels (mode, constrained rows, rows beyond c) must agree exactly with Region.phi
    from couplet.solvers.sph.geometry import classify_rows, rows_beyond

    rng = np.random.default_rng(5)
    regions = [Region([0.0, 0.2], [1.0, 0.8], [0, 0], [1.0, 1.0], [True, True], buffer=0.1),
               Region([0, 0], [2, 1], [0, 0], [2, 1], [True, False], hole=([0.8, 0.3], [1.2, 0.7]), buffer=0.07),
               Region([0, 0], [1, 1], [0, 0], [1, 1], [True, True], hole=([-0.1, 0.4], [0.3, 0.6]), buffer=0.05)]
    for reg in regions:
        n = 3000
        origin = np.array([-0.3, -0.2, 0.0])
        x = np.zeros((n + 5, 3))                                 # engine frame, rows beyond n unused
        x[:n, :2] = rng.uniform(-0.1, 1.0, (n, 2)) * reg.length * 1.1 - origin[:2]
        types = rng.integers(0, 3, n + 5).astype(np.int32) * (rng.random(n + 5) < 0.3)
        wlocal = (rng.random(n + 5) < 0.9).astype(float)
        phi = reg.phi(x[:n, :2] + origin[:2])
        mode = np.full(n + 5, 7, np.int8)
        rows = classify_rows(x, origin, types, wlocal, n, 2, reg.buffer, *reg.kernel_args(), mode)
        buffer = (types[:n] == 0) & (phi < reg.buffer)
        np.testing.assert_array_equal(mode[:n], buffer.astype(np.int8))
        assert (mode[n:] == 7).all()
        np.testing.assert_array_equal(rows, np.flatnonzero(buffer & (wlocal[:n] > 0.5)))
        gone = rows_beyond(x, origin, types, n, 2, *reg.kernel_args())
        np.testing.assert_array_equal(gone, np.flatnonzero((types[:n] == 0) & (phi < 0.0)))
        assert 0 < len(gone) < len(rows) < n


def test_periodic_images_of_the_pushed_points():
    # every point within r of a periodic face gets its image (images of images at the corners), in
    # a fixed order: the originals, then per periodic axis the images near its lower, then upper face
    from couplet.interface.geometry import PeriodicBox

    rng = np.random.default_rng(3)
    x = rng.random((500, 2)) * [2.0, 1.0]
    pts, idx = PeriodicBox((0.0, 0.0), (2.0, 1.0), (True, True)).images(x, 0.1)
    ref, ref_idx = x, np.arange(len(x))
    for a, L in ((0, 2.0), (1, 1.0)):
        lo, hi = np.flatnonzero(ref[:, a] < 0.1), np.flatnonzero(ref[:, a] >= L - 0.1)
        shift = np.zeros(2)
        shift[a] = L
        ref, ref_idx = np.concatenate([ref, ref[lo] + shift, ref[hi] - shift]), np.concatenate([ref_idx, ref_idx[lo],
                                                                                               ref_idx[hi]])
    np.testing.assert_array_equal(pts, ref)
    np.testing.assert_array_equal(idx, ref_idx)
    only_x, _ = PeriodicBox((0.0, 0.0), (2.0, 1.0), (True, False)).images(x, 0.1)
    assert len(only_x) == len(x) + ((x[:, 0] < 0.1) | (x[:, 0] >= 1.9)).sum()


def uniform_flow_case(V=0.5, t_end=0.1, dt_comm=1.25e-3, separate=False):
    """A fully periodic box with a uniform flow across a fine band and the coarse rest: particles
    leave the band at its top truncation line and must be inserted at its bottom one."""
    problem = {"kind": "periodic", "box": [0.5, 1.0], "eta": 0.1, "c": 10.0, "v0": [0.0, V]}
    field = lambda src, r: {"from": src, "spatial": {"kind": "sph_quintic", "r": r},   # noqa: E731
                            "temporal": {"kind": "extrapolate"}}
    raw = {"run": {"t_end": t_end, "dt_comm": dt_comm, "timeout": 60.0},
           "problem": problem,
           "domains": {"fine": {"solver": "sph", "params": {"spacing": 0.025, "dt": 6.25e-4,
                                                            "region": [[0, 0.5], [0.1, 0.9]], "snapshots": 1,
                                                            "sample_every": 40}},
                       "coarse": {"solver": "sph", "params": {"spacing": 0.05, "dt": 1.25e-3,
                                                              "hole": [[0, 0.5], [0.425, 0.575]], "snapshots": 1,
                                                              "sample_every": 20}}},
           "interfaces": {"hybrid": {"domains": ["fine", "coarse"], "dim": 2,
                                     "fields": {"state_fine": field("fine", 0.075),
                                                "state_coarse": field("coarse", 0.1)}}}}
    if separate:     # velocity and density as two fields each way
        raw["interfaces"]["hybrid"]["fields"] = {
            "v_fine": field("fine", 0.075), "rho_fine": field("fine", 0.075),
            "v_coarse": field("coarse", 0.1), "rho_coarse": field("coarse", 0.1)}
    return from_dict(raw, "uniform-flow", "<test>")


@pytest.mark.parametrize("separate", [False, True])
def test_insertion_and_deletion_account_for_every_particle(tmp_path, separate):
    V, t_end = 0.5, 0.1
    res = run_inprocess(uniform_flow_case(V, t_end, separate=separate), tmp_path)
    for dom, spacing in (("fine", 0.025), ("coarse", 0.05)):
        m = res[dom]
        assert m["count_mismatch"] == 0                       # N = N0 + inserted - deleted, exactly
        assert m["mass_balance_residual"] < 1e-12
        expected = V * t_end * 0.5 / spacing ** 2             # particles through each truncation line
        assert expected * 0.8 <= m[f"inserted_{dom}"] <= expected * 1.2 + 0.5 / spacing
        assert abs(m[f"inserted_{dom}"] - m[f"deleted_{dom}"]) <= 0.5 / spacing + 1
        # the flow stays uniform across the truncation lines: no blow-up, no pressure kick
        with h5py.File(tmp_path / dom / "particles.h5") as f:
            snap = f[sorted(f.keys())[-1]]
            v = snap["v"][()][snap["type"][()] == 0]
        assert abs(v[:, 1] - V).max() < 0.1 * V and abs(v[:, 0]).max() < 0.1 * V


def test_coupled_couette_start(tmp_path):
    res = run_inprocess("sph-couette-transient", tmp_path,
                        ["run.t_end=0.00625", "problem.times=[0.00625]", "domains.fine.params.snapshots=0"])
    # the fine program resolves the sharp start next to the moving plate (7e-3 measured), the coarse
    # one sees the flow at rest below y = 0.69 and must stay undisturbed by the coupling (1e-4)
    assert res["fine"]["l2_error_fine_t1"] < 0.012 and res["coarse"]["l2_error_coarse_t1"] < 1e-3
    assert res["fine"]["count_mismatch"] == 0 == res["coarse"]["count_mismatch"]


def test_normal_pressure_correction_runs_the_couette_start(tmp_path):
    res = run_inprocess("sph-couette-transient", tmp_path,
                        ["run.t_end=0.00625", "problem.times=[0.00625]", "domains.fine.params.snapshots=0",
                         "domains.fine.params.pressure_correction=\"normal\"",
                         "domains.coarse.params.pressure_correction=\"normal\""])
    assert res["fine"]["l2_error_fine_t1"] < 0.012 and res["coarse"]["l2_error_coarse_t1"] < 1e-3


def test_pressure_correction_errors_name_the_key(tmp_path):
    with pytest.raises(ConfigError, match=r"pressure_correction.*expected one of \['density', 'normal', 'none'\]"):
        load_case("sph-couette-transient", ["domains.fine.params.pressure_correction=\"mirror\""])
    with pytest.raises(ConfigError, match=r"domains\.fine\.params\.buffer = 0\.02: pressure_correction = 'normal'"):
        run_inprocess("sph-couette-transient", tmp_path,
                      ["run.t_end=3.125e-4", "domains.fine.params.buffer=0.02",
                       "domains.fine.params.pressure_correction=\"normal\""])


def test_push_band_is_validated_at_load():
    for bad in ("0.0", "-0.1", "inf"):
        with pytest.raises(ConfigError, match=r"domains\.coarse\.params\.push_band.*finite (distance > 0|number)"):   # inf: at --set
            load_case("sph-couette-transient", [f"domains.coarse.params.push_band={bad}"])
    load_case("sph-couette-transient", ["domains.coarse.params.push_band=0.3"])


def test_too_narrow_overlap_is_a_clear_error(tmp_path):
    with pytest.raises(ConfigError, match="widen the overlap"):
        run_inprocess("sph-couette-transient", tmp_path,
                      ["run.t_end=3.125e-4", "domains.fine.params.region=[[0.0, 0.25], [0.69, 1.0]]"])


def test_dt_comm_must_be_whole_steps(tmp_path):
    with pytest.raises(ConfigError, match="whole number"):
        run_inprocess("sph-couette-transient", tmp_path, ["run.dt_comm=1e-4", "run.t_end=1.25e-3"])


HARD = ["problem.box=[0.3, 1.0]", "domains.coarse.params.spacing=0.05", "domains.coarse.params.cell_area=0.0025",
        "domains.coarse.params.region=[[0, 0.3], [0.35, 1.0]]", "domains.fine.params.region=[[0, 0.3], [0, 0.64]]",
        "domains.fine.params.report=[[0, 0.3], [0, 0.5]]", "domains.coarse.params.report=[[0, 0.3], [0.5, 1.0]]",
        "interfaces.hybrid.fields.state_coarse.spatial.r=0.1",
        "domains.fine.params.snapshots=0", "domains.coarse.params.snapshots=0"]


def test_mass_ratio_16_with_dt_ratio_16_is_stable(tmp_path):
    # the hard case of the paper: m2 = 16 m1 (spacing 4x), dt2 = 16 dt1 (at the viscous limit of the coarse)
    res = run_inprocess("sph-couette-transient", tmp_path,
                        HARD + ["domains.coarse.params.dt=3.125e-4", "run.dt_comm=6.25e-4", "run.t_end=0.0125",
                                "problem.times=[0.0125]"])
    assert res["coarse"]["l2_error_coarse_t1"] < 0.02 and res["fine"]["l2_error_fine_t1"] < 1e-3
    assert res["fine"]["count_mismatch"] == 0 == res["coarse"]["count_mismatch"]


def test_coarse_dt_far_beyond_its_limit_stops_with_the_reason(tmp_path):
    with pytest.raises(ConfigError, match=r"domains\.coarse\.params: dt = 0.00125 is 4 times the viscosity"):
        run_inprocess("sph-couette-transient", tmp_path,
                      HARD + ["domains.coarse.params.dt=1.25e-3", "run.dt_comm=1.25e-3", "run.t_end=0.0125"])


def test_constraints_equal_a_fresh_sample_of_the_frames(tmp_path, monkeypatch):
    # the constrained velocities and densities are the other program's frames sampled at the rows
    # with the case's samplers, extrapolated linearly from the last two exchanges: checked against
    # SphQuintic's operator on the raw frames (periodic images added as the interface does) and
    # the extrapolation formula written out, every step of both programs
    from couplet.interface import spatial
    from couplet.solvers.sph.hybrid import LayerConstraint

    checked = {"impose": 0, "density": 0}
    impose, after_density = LayerConstraint.impose, LayerConstraint.after_density

    def fresh(self, system, rows, t, col, width):
        uniface, name, cfg, _ = self.recv["velocity"]
        q = system.physical(rows)
        stamps = [s for s in (self.t_k, self.t_prev) if s is not None]
        tables = []
        for s in stamps:
            src, vals = uniface.fetch_points(name, s), uniface.fetch_values(name, s)
            if uniface.periodic is not None:
                src, idx = uniface.periodic.images(src, cfg.spatial.r)
                vals = vals[idx]
            tables.append(spatial.SphQuintic(cfg.spatial.r).operator(src, q) @ vals[:, col:col + width])
        if len(tables) == 1 or t <= self.t_k:
            return tables[0]
        a = (t - self.t_k) / (self.t_k - self.t_prev)
        return (1 + a) * tables[0] - a * tables[1]

    def checked_impose(self, system, t):
        impose(self, system, t)
        rows = self._rows
        if self.t_k is not None and len(rows):
            np.testing.assert_allclose(system.p.v[rows, :2], fresh(self, system, rows, t, 0, 2), rtol=1e-9, atol=1e-12)
            checked["impose"] += 1

    def checked_density(self, system):
        after_density(self, system)
        rows = self._rows
        if self.t_k is not None and len(rows):
            np.testing.assert_allclose(system.d[rows] * system.fluid.mass,
                                       fresh(self, system, rows, system.t, 2, 1)[:, 0], rtol=1e-9)
            checked["density"] += 1

    monkeypatch.setattr(LayerConstraint, "impose", checked_impose)
    monkeypatch.setattr(LayerConstraint, "after_density", checked_density)
    run_inprocess("sph-couette-transient", tmp_path, ["run.t_end=1.25e-3", "problem.times=[1.25e-3]",
                                                      "domains.fine.params.snapshots=0",
                                                      "domains.coarse.params.snapshots=0"])
    assert checked["impose"] > 60 + 16 and checked["density"] > 60 + 16    # both programs, every step


def test_sph_needs_a_temporal_sampler_of_explicit_coupling(tmp_path):
    with pytest.raises(ConfigError, match=r"fields\.state_coarse\.temporal: .*'extrapolate'.*'hold'"):
        run_inprocess("sph-couette-transient", tmp_path, [
            "run.t_end=1.25e-3", 'interfaces.hybrid.fields.state_coarse.temporal={kind="exact"}'])
