"""SPH cases at a tiny size, in-process (every domain's run(ctx) in a thread, coupled through a Hub)."""
import numpy as np
import pytest

from couplet.run.case import load_case
from couplet.run.twin import run_inprocess


def test_couette_single_resolution(tmp_path):
    m = run_inprocess("sph-couette-transient-single", tmp_path,
                      ["run.t_end=0.05", "domains.sph.params.problem.times=[0.01, 0.05]"])["sph"]
    assert m["time_t1"] == pytest.approx(0.01, abs=1e-12)
    assert 1e-4 < m["l2_error_t1"] < 0.01
    assert 1e-4 < m["max_l2_error"] < 0.01
    assert (tmp_path / "sph" / "fields.h5").is_file()


def test_case_validation_names_the_key():
    from couplet.interface.errors import ConfigError

    with pytest.raises(ConfigError, match="kernel"):
        load_case("sph-couette-transient-single", ["domains.sph.params.kernel=cubic"])
    with pytest.raises(ConfigError, match="eta"):
        load_case("sph-couette-transient-single", ["problem.eta=-1"])


def test_perturbation_transverse_decay(tmp_path):
    res = run_inprocess("sph-perturbation", tmp_path, ["run.t_end=0.05"])
    for dom in ("fine", "coarse"):
        # the Espanol-Revenga friction is 4 % weak on a lattice at rc = 3 spacing
        assert 0.01 < res[dom]["decay_rate_rel_error"] < 0.08
        assert res[dom]["count_mismatch"] == 0


def test_perturbation_longitudinal_wave_speed(tmp_path):
    res = run_inprocess("sph-perturbation", tmp_path,
                        ["run.t_end=0.15", "problem.perturbation=\"longitudinal\""])
    for dom in ("fine", "coarse"):
        assert res[dom]["wave_speed_rel_error"] < 0.03
        # damped at the rate of linear theory: 5 % here, 3 % at one resolution (35 % before the
        # constrained layers drifted with the other program's v(t + dt/2), see the case README)
        assert res[dom]["wave_damping_rel_error"] < 0.1
        assert res[dom]["count_mismatch"] == 0 and res[dom]["mass_balance_residual"] < 1e-12


@pytest.mark.slow
def test_couette_two_resolutions_full(tmp_path):
    # the contract case at full length: each sub-domain's error stays at its resolution's level
    # and the whole channel (fine part y >= 0.69, coarse below) is as accurate as the all-fine run
    res = run_inprocess("sph-couette-transient", tmp_path / "c")
    single = run_inprocess("sph-couette-transient-single", tmp_path / "s",
                           ["problem.box=[0.25, 1.0]", "domains.sph.params.spacing=0.0125",
                            "domains.sph.params.dt=1.953125e-5"])["sph"]
    assert res["fine"]["max_l2_error"] < 1e-2 and res["coarse"]["max_l2_error"] < 6e-3
    for k in (1, 2, 3):
        combined = (0.31 * res["fine"][f"l2_error_fine_t{k}"] ** 2
                    + 0.69 * res["coarse"][f"l2_error_coarse_t{k}"] ** 2) ** 0.5
        assert combined < 1.1 * single[f"l2_error_t{k}"]
    assert res["fine"]["particle_steps_fine"] + res["coarse"]["particle_steps_coarse"] < \
        0.5 * single["particle_steps_sph"]


@pytest.mark.slow
def test_poiseuille_converges_with_resolution():
    from test_sph import _run_poiseuille

    errors = [_run_poiseuille(dx, "morris")[0] for dx in (0.1 / 3 * 2, 0.05, 0.025)]   # box 0.4 needs rc <= 0.2
    assert errors[0] > errors[1] > errors[2] and errors[2] < 2e-3


@pytest.mark.slow
def test_cylinder_drag_against_single_resolution(tmp_path):
    coupled = run_inprocess("sph-cylinder-channel", tmp_path / "c")
    single = run_inprocess("sph-cylinder-channel-single", tmp_path / "s")
    assert coupled["fine"]["drag"] == pytest.approx(single["sph"]["drag"], rel=0.03)
    assert coupled["fine"]["u_mean_fine"] == pytest.approx(single["sph"]["u_mean_sph"], rel=0.01)
    assert coupled["fine"]["count_mismatch"] == 0 == coupled["coarse"]["count_mismatch"]


def _last_snapshot(folder):
    import h5py

    with h5py.File(folder / "particles.h5") as f:
        snap = f[sorted(f.keys(), key=lambda k: f[k].attrs["step"])[-1]]
        return int(snap.attrs["step"]), snap["id"][()], snap["x"][()], snap["v"][()]


def test_restart_continues_bit_identically(tmp_path):
    # thermal noise on (kT > 0): the restarted run must also continue the pair random numbers
    base = ["problem.kT=1e-4", "problem.times=[0.005, 0.0125]", "domains.sph.params.profile_bins=10"]
    whole = run_inprocess("sph-couette-transient-single", tmp_path / "a", base + ["run.t_end=0.0125"])["sph"]
    run_inprocess("sph-couette-transient-single", tmp_path / "b",
                  base + ["run.t_end=0.00625", "domains.sph.params.checkpoint_every=0.00625"])
    ckpt = tmp_path / "b" / "sph" / "checkpoint.h5"
    resumed = run_inprocess("sph-couette-transient-single", tmp_path / "c",
                            base + ["run.t_end=0.0125", f"domains.sph.params.restart=\"{ckpt}\""])["sph"]
    for key in ("l2_error_t1", "l2_error_t2", "max_l2_error", "u_mean_sph"):
        assert resumed[key] == whole[key], key        # measured before and after the checkpoint
    step_a, ids_a, x_a, v_a = _last_snapshot(tmp_path / "a" / "sph")
    step_c, ids_c, x_c, v_c = _last_snapshot(tmp_path / "c" / "sph")
    assert step_a == step_c == 160
    assert np.array_equal(ids_a, ids_c) and np.array_equal(x_a, x_c) and np.array_equal(v_a, v_c)
    assert np.abs(v_a[:, 1]).max() > 0             # the noise moved the particles off the lattice


def test_restart_refuses_a_mismatched_checkpoint(tmp_path):
    from couplet.interface.errors import ConfigError

    run_inprocess("sph-couette-transient-single", tmp_path / "b",
                  ["run.t_end=7.8125e-4", "domains.sph.params.checkpoint_every=7.8125e-4"])
    ckpt = tmp_path / "b" / "sph" / "checkpoint.h5"
    with pytest.raises(ConfigError, match=r"params\.restart: .* run\.seed = 1, this run has 2"):
        run_inprocess("sph-couette-transient-single", tmp_path / "c",
                      ["run.t_end=0.0125", "run.seed=2", f"domains.sph.params.restart=\"{ckpt}\""])
    with pytest.raises(ConfigError, match=r"params\.checkpoint_every: checkpoints are implemented for a single"):
        run_inprocess("sph-couette-transient", tmp_path / "d",
                      ["run.t_end=3.125e-4", "domains.fine.params.checkpoint_every=3.125e-4"])
