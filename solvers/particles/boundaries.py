"""Boundaries of a particle domain that ends inside the fluid: truncation line, open boundary,
adaptive tangential force (usable by DPD and MD; all normal to y).

- **Truncation line** (`TruncationLine`) at y = y_t with the fluid below (or above): a particle that crosses
  it is reflected specularly in the boundary's frame (v_y -> -v_y; the line does not move along y,
  so the tangential components are those of any frame moving along it), and every particle at
  distance h < rc below it feels the **boundary pressure force** of the fluid missing beyond it,
  pushing it away from the line,

      F_w(h) = pi n int_h^rc g(r) F_C(r) (r^2 - h^2) dr,

  n the number density and g(r) the *measured* pair correlation of the bulk fluid (with g = 1 it
  is 14 % off for the standard DPD fluid). Integrated over the layer it is the missing virial
  pressure: int_0^rc n F_w(h) dh = (2 pi / 3) n^2 int r^3 F_C g dr = p - n kT. The remaining
  near-line density ripple is flattened by the per-bin adaptive correction of walls.Walls (the
  line takes the place of the top frozen layer there).
- **Open boundary** (`OpenBoundary`): particles beyond the plane are deleted; particles are
  inserted by accumulated flux (N += n A v_n dt, one insertion per whole particle) at random
  points of a thin slab inside the plane kept at least `min_distance` from every particle, with
  velocities from the Maxwellian about the imposed mean. Its `ledger` counts inserted and
  deleted particles, so inserted - deleted = change in N over any interval is checked, not estimated.
- **Adaptive tangential force** (`TangentialForce`): F_t = -(C (u - u_BC) + I) w(h), written with
  the minus sign so that it damps (the slide's F_t = C (v_t - v_BC) w(h) with C > 0 amplifies the
  error), its integral part I adapted each interval of length T: I += (C^2 T / 4)(u - u_BC), the
  gain that damps the layer's mean critically (d<u>/dt = F/m: e'' + C e' + (C^2/4) e = 0).
"""
from __future__ import annotations

import numpy as np
from numba import njit


def dpd_conservative(r, a: float, rc: float = 1.0):
    """The DPD conservative pair force magnitude a (1 - r/rc) for r < rc."""
    r = np.asarray(r, float)
    return np.where(r < rc, a * (1.0 - r / rc), 0.0)


def boundary_pressure_force(h, r, g, n: float, force_r):
    """F_w(h) = pi n int_h^rc g(r) F_C(r) (r^2 - h^2) dr, by the trapezoidal rule on the grid r.

    r, g: the measured g(r) on an ascending grid reaching rc (g of the bulk fluid);
    force_r: F_C at r (zero beyond rc). h: distances (array)."""
    r, g, fr = (np.asarray(a, float) for a in (r, g, force_r))
    h = np.atleast_1d(np.asarray(h, float))
    out = np.empty(len(h))
    for k, hk in enumerate(h):                     # a few hundred table points, once per run
        rr = np.concatenate([[hk], r[r > hk]])
        gg = np.interp(rr, r, g)
        ff = np.interp(rr, r, fr)
        out[k] = np.pi * n * np.trapezoid(gg * ff * (rr * rr - hk * hk), rr) if len(rr) > 1 else 0.0
    return out


def virial_excess_pressure(r, g, n: float, force_r) -> float:
    """(2 pi / 3) n^2 int r^3 F_C(r) g(r) dr: the pair (virial) part of the pressure, p - n kT."""
    r, g, fr = (np.asarray(a, float) for a in (r, g, force_r))
    return float(2.0 * np.pi / 3.0 * n * n * np.trapezoid(r ** 3 * fr * g, r))


@njit(cache=True)
def reflect_below(x, v, types, n, fluid_types, y_t):
    """Specular reflection of fluid particles that crossed y_t from below (rows [0, n))."""
    crossed = 0
    for i in range(n):
        if types[i] >= fluid_types or x[i, 1] < y_t:
            continue
        x[i, 1] = min(2.0 * y_t - x[i, 1], np.nextafter(y_t, -np.inf))
        v[i, 1] = -abs(v[i, 1])
        crossed += 1
    return crossed


@njit(cache=True)
def reflect_above(x, v, types, n, fluid_types, y_t):
    """Specular reflection of fluid particles that crossed y_t from above (rows [0, n))."""
    crossed = 0
    for i in range(n):
        if types[i] >= fluid_types or x[i, 1] >= y_t:
            continue
        x[i, 1] = 2.0 * y_t - x[i, 1]
        v[i, 1] = abs(v[i, 1])
        crossed += 1
    return crossed


@njit(cache=True)
def add_table_force(x, f, types, n, fluid_types, y_t, dh, table, sign):
    """f_y -= sign F_w(h) for fluid particles at h = sign (y_t - y) in [0, rc) (sign +1: the fluid
    below the line, -1: above); table[k] = F_w(k dh), linear in between."""
    m = table.shape[0] - 1
    for i in range(n):
        if types[i] >= fluid_types:
            continue
        s = sign * (y_t - x[i, 1]) / dh
        if s < 0.0 or s >= m:
            continue
        k = int(s)
        w = s - k
        f[i, 1] -= sign * ((1.0 - w) * table[k] + w * table[k + 1])


class TruncationLine:
    """An end y_t of a particle domain inside the fluid: specular reflection and F_w(h).

    side "top": the fluid lies below the line (the domain's top end); "bottom": above it."""

    def __init__(self, y_t: float, rc: float, n: float, r, g, force_r, points: int = 201, side: str = "top"):
        if side not in ("top", "bottom"):
            raise ValueError(f"side must be 'top' or 'bottom', got {side!r}")
        self.y_t = float(y_t)
        self.side = side
        self.sign = 1.0 if side == "top" else -1.0
        self.rc = float(rc)
        self.h = np.linspace(0.0, self.rc, points)
        self.table = boundary_pressure_force(self.h, r, g, n, force_r)
        self.table[-1] = 0.0
        self.dh = self.h[1] - self.h[0]
        self.crossed = 0

    def reflect(self, p, fluid_types) -> int:
        kernel = reflect_below if self.side == "top" else reflect_above
        k = kernel(p.x, p.v, p.type, p.n, fluid_types, self.y_t)
        self.crossed += k
        return k

    def apply(self, p, fluid_types) -> None:
        add_table_force(p.x, p.f, p.type, p.n, fluid_types, self.y_t, self.dh, self.table, self.sign)


# ---------------------------------------------------------------------------------- open boundary
@njit(cache=True)
def rows_beyond(x, types, n, fluid_types, y_b, above):
    """Rows [0, n) of fluid particles beyond the plane y_b (above it when `above`), ascending."""
    out = np.empty(n, np.int64)
    k = 0
    for i in range(n):
        if types[i] >= fluid_types:
            continue
        if (x[i, 1] >= y_b) if above else (x[i, 1] < y_b):
            out[k] = i
            k += 1
    return out[:k]


@njit(cache=True)
def far_enough(cand, x, n, box, periodic, d2min):
    """For each candidate point, whether every particle (rows [0, n)) is at least sqrt(d2min) away."""
    ok = np.ones(cand.shape[0], np.bool_)
    for c in range(cand.shape[0]):
        for i in range(n):
            r2 = 0.0
            for d in range(3):
                dx = cand[c, d] - x[i, d]
                if periodic[d]:
                    dx -= box[d] * np.rint(dx / box[d])
                r2 += dx * dx
            if r2 < d2min:
                ok[c] = False
                break
    return ok


@njit(cache=True)
def apart(cand, placed, box, periodic, d2min, want):
    """Indices of up to `want` candidates, greedily, each at least sqrt(d2min) from the placed
    points and from the candidates taken before it."""
    taken = np.empty(min(want, cand.shape[0]), np.int64)
    k = 0
    for c in range(cand.shape[0]):
        if k == taken.shape[0]:
            break
        ok = True
        for j in range(placed.shape[0] + k):
            q = placed[j] if j < placed.shape[0] else cand[taken[j - placed.shape[0]]]
            r2 = 0.0
            for d in range(3):
                dx = cand[c, d] - q[d]
                if periodic[d]:
                    dx -= box[d] * np.rint(dx / box[d])
                r2 += dx * dx
            if r2 < d2min:
                ok = False
                break
        if ok:
            taken[k] = c
            k += 1
    return taken[:k]


class OpenBoundary:
    """Deletion beyond the plane y_b and flux-driven insertion inside it, with an exact ledger.

    side "top": the fluid lies below y_b; "bottom": above. v_n is the imposed inflow speed
    (positive into the domain); insertions go into the slab of depth `depth` inside the plane."""

    def __init__(self, y_b: float, side: str, box, n: float, kT: float, mass: float = 1.0,
                 depth: float = 0.5, min_distance: float = 0.3, periodic=(True, False, True), seed: int = 1):
        if side not in ("top", "bottom"):
            raise ValueError(f"side must be 'top' or 'bottom', got {side!r}")
        self.y_b, self.side = float(y_b), side
        self.box = np.asarray(box, float)
        self.periodic = np.asarray(periodic, np.bool_)
        self.n, self.kT, self.mass = float(n), float(kT), float(mass)
        self.depth, self.min_distance = float(depth), float(min_distance)
        self.area = self.box[0] * self.box[2]
        self.rng = np.random.default_rng([seed, 0x0BE7])
        self.pending = 0.0             # accumulated inflow, in particles
        self.next_id = None
        self.ledger = {"inserted": 0, "deleted": 0}      # counted since the start

    def delete(self, p, fluid_types) -> int:
        """Delete own particles that are beyond the plane; returns how many."""
        rows = rows_beyond(p.x, p.type, p.n_local, fluid_types, self.y_b, self.side == "top")
        p.remove(rows)
        self.ledger["deleted"] += len(rows)
        return len(rows)

    def insert(self, p, v_n: float, mean_v, dt: float, fluid_type: int = 0, tries: int = 50) -> int:
        """Accumulate n A v_n dt and insert the whole particles it holds (none while v_n <= 0)."""
        self.pending += self.n * self.area * max(float(v_n), 0.0) * dt
        want = int(self.pending)
        if want == 0:
            return 0
        if self.next_id is None:
            self.next_id = int(p.id[: p.n].max()) + 1 if p.n else 0
        sign = -1.0 if self.side == "top" else 1.0
        got = []
        for _ in range(tries):             # a few vectorised rounds of candidates, not a loop over particles
            cand = self.rng.random((4 * want, 3)) * np.array([self.box[0], self.depth, self.box[2]])
            cand[:, 1] = self.y_b + sign * cand[:, 1]
            if self.side == "top":
                cand[:, 1] = np.minimum(cand[:, 1], np.nextafter(self.y_b, -np.inf))
            ok = far_enough(cand, p.x, p.n, self.box, self.periodic, self.min_distance ** 2)
            placed = np.array(got).reshape(-1, 3)
            keep = apart(cand[ok], placed, self.box, self.periodic, self.min_distance ** 2, want - len(got))
            got.extend(cand[ok][keep])
            if len(got) >= want:
                break
        k = len(got)
        if k:
            x = np.array(got)
            v = np.asarray(mean_v, float) + self.rng.normal(0.0, np.sqrt(self.kT / self.mass), (k, 3))
            ids = np.arange(self.next_id, self.next_id + k, dtype=np.int64)
            self.next_id += k
            p.append_local(x, v, ids, np.full(k, fluid_type, np.int32))
        self.pending -= k
        self.ledger["inserted"] += k
        return k


# ------------------------------------------------------------------------- tangential force
@njit(cache=True)
def add_tangential(x, f, types, wlocal, n, fluid_types, y_t, width, amplitude):
    """f_x += amplitude w(h) for own fluid particles at h = y_t - y in [0, width), w = 2 (1 - h/width)."""
    for i in range(n):
        if types[i] >= fluid_types:
            continue
        h = y_t - x[i, 1]
        if 0.0 <= h < width:
            f[i, 0] += amplitude * 2.0 * (1.0 - h / width)


@njit(cache=True)
def layer_mean_vx(x, v, types, wlocal, n, fluid_types, y_t, width):
    """(sum v_x, count) of own fluid particles within width below y_t."""
    s, c = 0.0, 0.0
    for i in range(n):
        if types[i] >= fluid_types or wlocal[i] < 0.5:
            continue
        h = y_t - x[i, 1]
        if 0.0 <= h < width:
            s += v[i, 0]
            c += 1.0
    return s, c


class TangentialForce:
    """F_t = -(C e + I) w(h) on particles within `width` of a boundary, e = <v_x> - u_BC over an
    interval of length T; the integral part I += (C^2 T / 4) e each interval (a PI controller, C > 0)."""

    def __init__(self, y_t: float, width: float, u_bc: float, gain: float, interval: float):
        self.y_t, self.width, self.u_bc, self.gain = float(y_t), float(width), float(u_bc), float(gain)
        self.k_i = 0.25 * self.gain ** 2 * float(interval)
        self.integral = 0.0
        self.error = 0.0
        self.sum = np.zeros(2)
        self.history = []

    def apply(self, p, fluid_types) -> None:
        amp = -(self.gain * self.error + self.integral)
        add_tangential(p.x, p.f, p.type, p.wlocal, p.n, fluid_types, self.y_t, self.width, amp)

    def sample(self, p, fluid_types) -> None:
        self.sum += layer_mean_vx(p.x, p.v, p.type, p.wlocal, p.n, fluid_types, self.y_t, self.width)

    def adapt(self, sums) -> float:
        """End an interval with the rank-summed (sum v_x, count); returns the interval's error."""
        if sums[1] <= 0:
            return float("nan")
        self.error = sums[0] / sums[1] - self.u_bc
        self.integral += self.k_i * self.error
        self.history.append(self.error)
        self.sum[:] = 0.0
        return self.error
