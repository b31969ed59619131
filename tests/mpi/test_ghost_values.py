"""Ghost values from their owners (`Decomposition.exchange_ghost_values`) on 1, 2 and 4 ranks, and
in Newton mode the sums on ghosts back to their owners (`Decomposition.add_ghost_sums`).

The module is also the MPI worker: `mpiexec -n R python test_ghost_values.py [GRID, BOX, NEWTON]`
builds a particle system, gives every own particle the value f(id), every ghost NaN, exchanges, and
checks every ghost; in Newton mode it then gives every ghost g(id) and checks what its owner got.
"""
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

HERE = Path(__file__).resolve()


def owner_value(ids):
    return np.stack([1.5 * ids + 0.25, -ids.astype(float)], axis=1)


def check_ghost_values(comm, box, grid, shear=None, newton=False):
    from couplet.solvers.particles.system import ParticleSystem

    s = ParticleSystem(comm, box, (True, True, True), 1.0, shear_rate=shear, grid=grid, newton=newton)
    assert s.dec.newton == newton
    g = np.random.default_rng(3)
    n = int(3 * np.prod(box))
    s.set_particles(g.random((n, 3)) * box, g.normal(size=(n, 3)), np.arange(n) * 3 + 1, np.zeros(n, np.int32))
    s.refresh(0.7)
    p = s.p
    values = np.full((p.n, 2), np.nan)
    own = p.wlocal[: p.n] > 0.5
    values[own] = owner_value(p.id[: p.n][own])
    s.dec.exchange_ghost_values(p, values)
    assert (~own).sum() > 0
    assert np.array_equal(values, owner_value(p.id[: p.n])), "a ghost did not get its owner's value"
    if newton:
        check_ghost_sums(s)
    return int((~own).sum())


def check_ghost_sums(s):
    """Every ghost lies above its rank's brick along the Newton axis; its owner (the rank above)
    gets its value added, and only the own particles within rc of the lower face get anything."""
    p, dec = s.p, s.dec
    a = dec.newton_axis
    sums = np.zeros((p.n, 2))
    ghost = np.arange(p.n) >= p.n_local
    assert np.all(p.wlocal[: p.n] == ~ghost) and np.all(p.x[: p.n][ghost, a] >= dec.hi[a])
    sums[ghost] = owner_value(p.id[: p.n][ghost])
    dec.add_ghost_sums(p, [sums])
    own = slice(0, p.n_local)
    near = p.x[own, a] < dec.lo[a] + dec.rc
    got = np.abs(sums[own]).sum(axis=1) > 0
    assert np.all(got <= near) and got.any(), "a sum went to a particle that cannot be a ghost below"
    assert np.array_equal(sums[own][got], owner_value(p.id[own][got]))
    total = dec.allreduce(np.array([sums[own].sum(), sums[p.n_local: p.n].sum(), got.sum(), ghost.sum()]))
    assert np.isclose(total[0], total[1]) and total[2] == total[3], "sums were lost or counted twice"


def test_lees_edwards_images_get_their_own_values():
    assert check_ghost_values(None, np.array([5.0, 6.0, 5.0]), None, shear=0.5) > 0


@pytest.mark.mpi
@pytest.mark.parametrize("ranks, grid, box, newton", [(2, [2, 1, 1], [8.0, 5.0, 5.0], False),
                                                      (4, [2, 2, 1], [8.0, 8.0, 5.0], False),
                                                      (2, [1, 1, 2], [5.0, 5.0, 8.0], True),
                                                      (3, [3, 1, 1], [9.0, 5.0, 5.0], True)])
def test_ghosts_get_their_owners_values(ranks, grid, box, newton):
    cmd = ["mpiexec", "-n", str(ranks), sys.executable, str(HERE), json.dumps([grid, box, newton])]
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=240)
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    assert proc.stdout.count("ghosts ok") == ranks


if __name__ == "__main__":
    from mpi4py import MPI

    grid, box, newton = json.loads(sys.argv[1])
    try:
        count = check_ghost_values(MPI.COMM_WORLD, np.array(box), grid, newton=newton)
        print(f"rank {MPI.COMM_WORLD.rank}: {count} ghosts ok", flush=True)
    except BaseException:
        import traceback

        traceback.print_exc()
        MPI.COMM_WORLD.Abort(1)
