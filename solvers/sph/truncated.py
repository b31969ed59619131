"""A truncated SDPD domain: a buffer with an equilibrium boundary condition (EBC) in place of the fluid beyond.

After Bian, Li, Deng & Karniadakis, Phys. Rev. E 92, 053302 (2015) (a truncated SDPD domain, its buffer
modelled as an equilibrium boundary condition). The problem box stays periodic; the slab
y in [Y0, L_y) with Y0 = L_y - params.ebc_width is the buffer and the fluid fills y in [0, Y0). Across
the periodic boundary the buffer touches both fluid faces (y = Y0 from above, y = 0 from below); a
width of at least rc keeps the two faces out of each other's kernel support, so the fluid is truncated
along y and sees only the buffer there.

The buffer particles are the initial lattice points of the slab (a regular arrangement; they never
move) and follow `SphSystem`'s constraint protocol (mode BUFFER: no kicks):

    impose        v = 0, so they do not drift
    after_drift   v drawn from the Maxwell distribution at kT: what the pair friction and pair noise of
                  the fluid next to them see (a thermal reservoir at rest). Fluid particles that crossed
                  a face are reflected specularly (y mirrored, v_y reversed)
    after_density their number density drawn from a Gaussian with the mean and variance of this step's
                  fluid summation densities ("gaussian"; the core particles, at least rc from the buffer,
                  whose supports are complete), or that mean alone ("mean"), or from that Gaussian
                  conditioned on the densities of the 12 nearest fluid particles ("kriging": simple
                  kriging with the covariance var c(r), c the normalised density correlation a periodic
                  run measured, zones.py's `spatial`; not validated: its one full-size run ended
                  at step 16,183 with non-finite positions, see the case README)

The pressure of the missing fluid is supplied by the buffer's conservative (pressure) pair force, the
equation of state of those drawn densities: a force conditioned on the fluid's own density statistics
at this step. Its pair forces on the fluid are the full SDPD ones (pressure, friction, noise). The
reflection guarantees the fluid's volume [0, Y0); in the case's 40,800 steps it never acted (the buffer's
pressure alone keeps the fluid out of the lattice).

The buffer is recognised by particle id.
"""
from __future__ import annotations

import numpy as np

from .physics import BUFFER, FLUID

KRIGING_NEIGHBOURS = 12      # fluid particles a buffer particle's density is conditioned on
KRIGING_NUGGET = 0.05        # added to the correlation matrix's diagonal (the measured one is not exactly positive)


def correlation_table(spatial: dict):
    """(r, c) for `EbcBuffer.correlation` from a measured density correlation (bins with 1000 pairs or more),
    starting at (0, 1)."""
    r, c = np.asarray(spatial["r"], float), np.asarray(spatial["density"], float)
    ok = np.isfinite(c) & (np.asarray(spatial.get("pairs", np.full(len(r), np.inf))) >= 1000)
    if ok.sum() < 3:
        raise ValueError("kriging: the reference's density correlation has fewer than 3 measured bins")
    # a pair's density product at short r is raised by the pair's own closeness (not a stationary covariance:
    # measured 1.7 at r = 0.5 spacing): clipped to [0, 1] and made non-increasing, a valid correlation shape
    c = np.minimum.accumulate(np.clip(c[ok], 0.0, 1.0))
    return np.concatenate([[0.0], r[ok]]), np.concatenate([[1.0], c])


class EbcBuffer:
    """The EBC buffer of one SPH system (module doc); `make` builds it from the initial particles."""

    def __init__(self, is_buffer, y0: float, rc: float, mass: float, kT: float, density: str, seed: int,
                 rank: int = 0):
        self.is_buffer = np.asarray(is_buffer, bool)        # by particle id
        self.y0, self.rc, self.mass, self.kT, self.density = float(y0), float(rc), float(mass), float(kT), density
        self.rng = np.random.default_rng([int(seed), 0xEB0, int(rank)])
        self.reflections = 0               # fluid particles reflected at the fluid faces (this rank)
        self.density_stats = np.zeros(3)   # sums over steps of the core's mean d, var d, and the step count

    def correlation(self, r):
        """The normalised equal-time correlation of the fluid's summation densities at distance r (kriging):
        1 at r = 0, linear between the measured bins, 0 beyond them."""
        return np.interp(r, self.corr_r, self.corr_c, right=0.0)

    @classmethod
    def make(cls, problem, params, x, ids, rc: float, mass: float, seed: int, rank: int = 0,
             spatial: dict | None = None) -> "EbcBuffer":
        """x: every initial particle position (physical), ids: their ids. The lattice points with y >= Y0
        become the buffer. spatial (kriging): a periodic run's measured correlations (zones.py's `spatial`)."""
        width, ly = float(params.ebc_width), float(problem.box[1])
        y0 = ly - width
        if width < rc * (1.0 - 1e-9):
            raise ValueError(f"ebc_width = {width:g} must be at least the kernel support rc = {rc:g} (the buffer"
                             " must keep the two fluid faces out of each other's reach)")
        if y0 < 3.0 * rc:
            raise ValueError(f"ebc_width = {width:g} leaves a fluid {y0:g} thick along y; it needs at least 3 rc ="
                             f" {3 * rc:g} (a core whose supports reach no buffer)")
        x, ids = np.asarray(x, float), np.asarray(ids, np.int64)
        buf = x[:, 1] >= y0
        is_buffer = np.zeros(int(ids.max()) + 1, bool)
        is_buffer[ids[buf]] = True
        ebc = cls(is_buffer, y0, rc, mass, problem.kT, params.ebc_density, seed, rank)
        if params.ebc_density == "kriging":
            ebc.corr_r, ebc.corr_c = correlation_table(spatial)
        return ebc

    # ------------------------------------------------------------------ the constraint protocol
    def _own_buffer_rows(self, system) -> np.ndarray:
        n = system.p.n
        return np.flatnonzero((system.mode[:n] == BUFFER) & (system.p.wlocal[:n] > 0.5))

    def classify(self, system) -> None:
        p, n = system.p, system.p.n
        buf = self.is_buffer[p.id[:n]] & (p.type[:n] == 0)
        system.mode[:n] = np.where(buf, BUFFER, FLUID)

    def impose(self, system, t: float) -> None:
        system.p.v[self._own_buffer_rows(system)] = 0.0

    def after_drift(self, system) -> None:
        """Fluid particles that crossed a fluid face are reflected specularly; the buffer gets its velocities."""
        rows = self._own_buffer_rows(system)
        p = system.p
        p.v[rows, :] = 0.0
        p.v[rows, :system.dim] = self.rng.normal(0.0, np.sqrt(self.kT / self.mass), (len(rows), system.dim))
        fluid = system.fluid_rows(FLUID)
        o = system.origin[1]
        y = p.x[fluid, 1] + o
        low, high = fluid[y < 0.0], fluid[y >= self.y0]
        p.x[low, 1] = -(p.x[low, 1] + o) - o
        p.x[high, 1] = 2.0 * self.y0 - (p.x[high, 1] + o) - o
        out = np.concatenate([low, high])
        p.v[out, 1] = -p.v[out, 1]
        self.reflections += len(out)

    def after_density(self, system) -> None:
        """The buffer's own rows get their drawn number densities (before the ghosts get their owners')."""
        fluid = system.fluid_rows(FLUID)
        y = system.physical(fluid)[:, 1]
        in_core = (y >= self.rc) & (y < self.y0 - self.rc)
        d = system.d[fluid[in_core]]
        cnt, s1, s2 = system.decomp.allreduce(np.array([len(d), d.sum(), (d * d).sum()]))
        if cnt < 2:
            raise ValueError("EBC buffer: no fluid particles in the core to take the density statistics from")
        mean = s1 / cnt
        var = max(s2 / cnt - mean * mean, 0.0)
        self.density_stats += (mean, var, 1.0)
        rows = self._own_buffer_rows(system)
        if self.density == "kriging":
            system.d[rows] = self._kriged(system, rows, fluid, mean, var)
            return
        spread = np.sqrt(var) if self.density == "gaussian" else 0.0
        system.d[rows] = mean + spread * self.rng.standard_normal(len(rows))

    def _kriged(self, system, rows, fluid, mean: float, var: float) -> np.ndarray:
        """Simple kriging: each buffer particle's density drawn from the Gaussian conditioned on the summation
        densities of its KRIGING_NEIGHBOURS nearest fluid particles, with the covariance var c(r) (`correlation`,
        plus a nugget KRIGING_NUGGET var on the diagonal for a positive definite system)."""
        from scipy.spatial import cKDTree

        if system.decomp.comm is not None:
            raise ValueError("ebc_density = 'kriging' runs on one rank (it conditions on every fluid particle)")
        box = np.asarray(system.decomp.box[:3], float)
        xf = np.mod(system.p.x[fluid, :3], box)
        xb = np.mod(system.p.x[rows, :3], box)
        k = min(KRIGING_NEIGHBOURS, len(fluid))
        _, idx = cKDTree(xf, boxsize=box).query(xb, k=k)
        rel = xf[idx] - xb[:, None, :]                             # (B, K, 3): neighbours about the buffer particle
        rel -= box * np.rint(rel / box)                            # (minimum image; then all within L/2 of it)
        pair = rel[:, :, None, :] - rel[:, None, :, :]
        cov = self.correlation(np.sqrt(np.einsum("bija,bija->bij", pair, pair))) + KRIGING_NUGGET * np.eye(k)
        c0 = self.correlation(np.sqrt(np.einsum("bia,bia->bi", rel, rel)))   # (B, K)
        lam = np.linalg.solve(cov, c0[:, :, None])[:, :, 0]
        d_obs = system.d[fluid][idx] - mean
        cond_mean = mean + (lam * d_obs).sum(1)
        cond_var = var * np.maximum(1.0 + KRIGING_NUGGET - (lam * c0).sum(1), 0.0)
        return cond_mean + np.sqrt(cond_var) * self.rng.standard_normal(len(rows))

    def normals(self, system):
        """None: the buffer's pair forces on the fluid are the full SDPD ones (module doc)."""
        return None

    def metrics(self) -> dict:
        mean, var, steps = self.density_stats
        out = {"ebc_reflections": float(self.reflections)}
        if steps == 0:
            return out
        return {**out, "buffer_density_mean": self.mass * mean / steps,
                "buffer_density_std": self.mass * np.sqrt(var / steps)}
