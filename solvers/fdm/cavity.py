"""The FDM cavity program (problem = "cavity"): lid-driven cavity, walls optionally from an interface.

Coupling (ports, see config.ports): a side listed in `cavity.coupled` fetches the peer's vector field
`wall_<side>` ((u, v) at the side's normal-value and tangential-value points, see MACGrid.wall_points) at
every exchange time, with the case's samplers; the field this domain sends (port `velocity`) gets (u, v)
at the cell centres, committed at t = 0 and every run.dt_comm. The run ends at run.t_end or, uncoupled, when max |du/dt| < steady_tol.
"""
from __future__ import annotations

import math

import numpy as np

from couplet.solvers.common.output import write_fields
from couplet.solvers.common.ports import wire

from .config import cavity_schedule, ports
from .ns2d import MACGrid


def run_cavity(ctx) -> dict:
    c = ctx.params.cavity
    sched = cavity_schedule(c, ctx.run, ctx.case.file, f"domains.{ctx.domain}.params.cavity.dt")  # checked at load
    dt, steps = sched.dt, sched.steps
    grid = MACGrid(c.n, c.L, c.nu, dt)
    npts, tpts = grid.wall_points("top")
    grid.set_wall("top", np.zeros((len(npts), 2)), np.c_[np.full(len(tpts), c.lid), np.zeros(len(tpts))])
    wired = wire(ctx, ports(ctx.params))
    sends = [(w.uniface, w.field) for w in wired["velocity"]]
    walls_in = {side: wired[f"wall_{side}"][0] for side in c.coupled}   # one each: a required port
    centres = np.stack(np.meshgrid(grid.xc, grid.xc, indexing="ij"), axis=-1).reshape(-1, 2)

    def exchange(t):
        if not sends:
            return
        uc, vc = grid.centre_velocity()
        for uni, fname in sends:
            uni.push(fname, centres, np.c_[uc.ravel(), vc.ravel()])
        for uni in {id(u): u for u, _ in sends}.values():
            uni.commit(t)

    def fetch_walls(t):
        for side in c.coupled:
            w = walls_in[side]
            npts, tpts = grid.wall_points(side)
            both = w.uniface.fetch(w.field, np.r_[npts, tpts], t, w.config.spatial, w.config.temporal)
            grid.set_wall(side, both[:len(npts)], both[len(npts):])

    exchange(0.0)
    fetch_walls(0.0)
    ctx.started()
    t, change, k = 0.0, math.inf, 0
    for k in range(1, steps + 1):
        change = grid.step()
        t = k * dt
        if sched.windowed and sched.exchange_after(k):
            exchange(t)
            if k < steps:
                fetch_walls(t)
        ctx.progress(t, k)
        if not c.coupled and not sends and c.steady_tol > 0 and change < c.steady_tol:
            break
    y, u = grid.centreline_u()
    x, v = grid.centreline_v()
    write_fields(ctx.out, {"centreline_u": ("y", y, {"u": u}), "centreline_v": ("x", x, {"v": v})})
    return {"u_min_centreline": float(u.min()), "v_max_centreline": float(v.max()),
            "v_min_centreline": float(v.min()), "max_divergence": float(np.abs(grid.divergence()).max()),
            "steady_change": change, "t": t, "dt": dt}
