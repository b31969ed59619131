"""The coupled channel program, one for both discretisations (fdm `problem = "channel"`, spectral).

u_t = nu u_yy + forcing on 0 < y < L from rest, walls u(0) = u_bottom, u(L) = u_top (start-up Couette
/ Poiseuille). Ports (declared by each solver's config with `channel_ports`): the profile u at the
grid points (y in the last coordinate, zeros elsewhere) is sent on port `u`, committed at t = 0 and
every exchange (every run.dt_comm, every step without one); a wall whose value a peer sends (port
`u_bottom` / `u_top`) is fetched at the wall point at the start of each step with the case's
samplers. Without coupled walls the run is checked against the analytic series.

A discretisation gives: y (grid points, ascending), step(u, walls, forcing, walls_old) -> u,
wall_shear(u) -> (du/dy at 0, at L), at_point(u, y) -> float, max_error(u, exact) with exact(y).
"""
from __future__ import annotations

import numpy as np

from couplet.solvers.common.ports import Port, wire

WALLS = ("u_bottom", "u_top")


def channel_ports() -> list[Port]:
    return [Port("u", "send", "the velocity profile u(y) at the grid points (y the last coordinate)",
                 quantity="velocity"),
            Port("u_bottom", "receive", "the bottom wall velocity, fetched at y = 0 each step (replaces u_bottom)",
                 quantity="velocity"),
            Port("u_top", "receive", "the top wall velocity, fetched at y = L each step (replaces u_top)",
                 quantity="velocity")]


def _points(y: np.ndarray, dim: int) -> np.ndarray:
    pts = np.zeros((len(y), dim))
    pts[:, -1] = y
    return pts


def run_channel(ctx, c, disc, sched) -> dict:
    """Run the channel with parameters `c` (L, nu, u_bottom, u_top, forcing, probe), discretisation
    `disc` and Schedule `sched`; returns the metrics."""
    from couplet.solvers.common.analytic import startup_channel
    from couplet.solvers.common.output import write_fields

    wired = wire(ctx, channel_ports())
    sends = wired["u"]
    walls_in = [(WALLS.index(name), w) for name in WALLS for w in wired[name]]
    wall_y = (0.0, c.L)
    pts = {id(w): _points(disc.y, w.uniface.dim) for w in sends}

    def exchange(t, u):
        for w in sends:
            w.uniface.push(w.field, pts[id(w)], u)
        for uni in ctx.unifaces.values():
            uni.commit(t)

    u = np.zeros(len(disc.y))
    u[0], u[-1] = c.u_bottom, c.u_top
    exchange(0.0, u)
    ctx.started()
    walls, t = [c.u_bottom, c.u_top], 0.0
    for k in range(sched.steps):
        for side, w in walls_in:
            q = _points(np.array([wall_y[side]]), w.uniface.dim)
            walls[side] = float(w.uniface.fetch(w.field, q, t, w.config.spatial, w.config.temporal)[0])
        u = disc.step(u, tuple(walls), c.forcing, walls_old=(u[0], u[-1]))
        t = (k + 1) * sched.dt
        if ctx.unifaces and sched.exchange_after(k + 1):
            exchange(t, u)
        ctx.progress(t, k + 1)
    s0, s1 = disc.wall_shear(u)
    metrics = {"u_mid": disc.at_point(u, 0.5 * c.L), "wall_shear_bottom": s0, "wall_shear_top": s1}
    if c.probe is not None:
        metrics["u_probe"] = disc.at_point(u, c.probe)
    if not walls_in:
        metrics["max_error_vs_analytic"] = disc.max_error(
            u, lambda y: startup_channel(y, t, c.L, c.nu, c.u_bottom, c.u_top, c.forcing))
    write_fields(ctx.out, {"profile": ("y", disc.y, {"u": u})}, {"time": t})
    return metrics
