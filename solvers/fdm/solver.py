"""The FDM solver program: one part of a 1D heat problem, coupled at its interface sides.

Each exchange pushes this domain's interior nodes as every field the case
says this domain sends (ports u, u_<side>), and fetches every field the peer sends
(ports u, u_<side>) at the boundary nodes marked "interface". Without run.dt_comm the domains exchange
every step at the current time (both need the same dt; the split then
reproduces the single-domain scheme exactly). With run.dt_comm they exchange
every dt_comm and the boundary data lag by one interval, interpolated in time
by the configured temporal sampler.
"""
from __future__ import annotations

import math

import numpy as np

from couplet.interface.errors import ConfigError
from couplet.solvers.common.output import write_fields
from couplet.solvers.common.ports import wire

from .config import heat1d_schedule, ports
from .heat1d import Heat1D, analytic, single_domain


def run(ctx) -> dict:
    p = ctx.params
    if p.problem == "channel":
        from .channel import run_channel

        return run_channel(ctx)
    if p.problem == "cavity":
        from .cavity import run_cavity

        return run_cavity(ctx)
    if p.problem == "heat2d":
        from .heat2d import run_heat2d

        return run_heat2d(ctx)
    sched = heat1d_schedule(p, ctx.run, ctx.case.file, f"domains.{ctx.domain}.params.dt")   # checked at load
    dt, steps = sched.dt, sched.steps
    solver = Heat1D(p.x[0], p.x[1], p.nx, p.D, dt, p.scheme)
    u = analytic(solver.x, 0.0, p.D, p.L)
    sides = {"left": (0, p.left_bc), "right": (1, p.right_bc)}  # node 0: x[0], node 1: x[-1]
    ends = np.array([0, len(u) - 1])
    for side, bc in sides.values():
        if bc == "dirichlet":
            u[ends[side]] = 0.0   # the analytic solution vanishes at x = 0 and x = L
    interior = solver.x[1:-1, None]

    wired = [w for ws in wire(ctx, ports(p)).values() for w in ws]
    # with dt_comm the data lag by one interval, unless the samplers read the peer's latest data
    # themselves (lagged samplers: Hold, Extrapolate); an adaptive interval needs those
    lagged = all(w.config.temporal.lagged for w in wired if w.port.direction == "receive")
    lag = 0.0 if ctx.run.dt_comm is None or lagged else ctx.run.dt_comm
    window = max(lag, dt, ctx.run.dt_comm or 0.0)       # received frames older than 3 windows go
    control = _controller(ctx, dt)
    next_exchange = [0]                                  # the step after which the next exchange comes
    exchanges = [0]

    def exchange(t: float) -> None:
        for w in wired:
            if w.port.direction == "send":
                w.uniface.push(w.field, interior, u[1:-1])
        for uniface in ctx.unifaces.values():
            uniface.commit(t)
        exchanges[0] += 1
        if control is not None:
            next_exchange[0] += max(1, round(control.next(t, u[1:-1]) / dt))

    def exchange_after(step: int) -> bool:
        if control is None:
            return sched.exchange_after(step)
        return step >= next_exchange[0] or step == steps      # both sides commit the end

    resumed, n0 = ctx.checkpoints.load(), 0      # run.restart: interfaces restored, continue at t
    if resumed is None:
        t = 0.0
        exchange(0.0)
    else:
        t, arrays, scalars = resumed
        u, n0, exchanges[0] = arrays["u"], scalars["n"], scalars["exchanges"]
    links = _links(ctx, wired, sides, np.array([solver.x[0], solver.x[-1]]), t)
    ctx.started()
    heat_out = np.zeros(len(links))
    for n in range(n0, steps):
        tau = max(0.0, t - lag)
        for uniface, receives in links:
            for name, field, side in receives:
                i = ends[side]
                u[i] = uniface.fetch(name, solver.x[i:i + 1, None], tau, field.spatial, field.temporal)[0]
                uniface.forget(tau - 3 * window)
        new = solver.step(u)
        for k, (uniface, receives) in enumerate(links):    # heat out through the face beside each ghost node
            for _, _, side in receives:
                own, ghost = (1, 0) if side == 0 else (-2, -1)
                face = new if p.scheme == "implicit" else u
                heat_out[k] += p.D * dt / solver.dx * (face[own] - u[ghost])
        u = new
        t = (n + 1) * dt
        exchanged = exchange_after(n + 1)
        if exchanged or control is not None:     # one audit entry per coupling interval (adaptive: per run.dt_comm)
            key = t if control is None else ctx.run.dt_comm * math.ceil(t / ctx.run.dt_comm - 1e-9)
            for k, (uniface, _) in enumerate(links):
                ctx.audit(uniface.name, "heat", key, heat_out[k])
            heat_out[:] = 0.0
        if exchanged:
            exchange(t)
        ctx.progress(t, n + 1)
        if exchanged and ctx.checkpoints.due(t):   # every interface committed t
            ctx.checkpoints.write(t, {"u": u}, {"n": n + 1, "exchanges": exchanges[0]})
    exact = analytic(solver.x, t, p.D, p.L)
    own = slice(1, -1)   # interior nodes: the ones this domain computes
    err = u[own] - exact[own]
    x_ref, u_ref = single_domain(p.L, round(p.L / p.dx), p.D, dt, steps, p.scheme)
    ref = np.interp(solver.x[own], x_ref, u_ref)
    write_fields(ctx.out, {"profile": ("x", solver.x, {"u": u, "u_analytic": exact})}, {"time": t})
    return {"l2_error_vs_analytic": float(np.sqrt(p.dx * np.sum(err**2))),
            "max_error_vs_analytic": float(np.max(np.abs(err))),
            "max_diff_vs_single_domain": float(np.max(np.abs(u[own] - ref))),
            "dt": dt, "exchanges": exchanges[0]}


def _controller(ctx, dt: float):
    """The adaptive interval of run.dt_comm_tol (None: the fixed run.dt_comm or every step); the
    received fields' samplers extrapolate the peer's latest data (config.check, at load)."""
    from couplet.interface.adaptive import IntervalController

    run = ctx.run
    if run.dt_comm_tol is None:
        return None
    return IntervalController(run.dt_comm_tol, max(run.dt_comm_min or dt, dt), run.dt_comm)


def _links(ctx, wired, sides, x, t0: float = 0.0):
    """Per interface: (uniface, [(field, config, boundary node)] it receives).

    A received field (port u or u_<side>) feeds the interface side whose boundary node lies inside the
    span of the points the peer pushed at t0 (the start, or the checkpoint a restart continues from)."""
    open_sides = {node for node, bc in sides.values() if bc == "interface"}
    links = {}
    for w in wired:
        if w.port.direction != "receive":
            continue
        pts = w.uniface.fetch_points(w.field, t0)[:, 0]
        fed = [n for n in open_sides if pts.min() - 1e-9 <= x[n] <= pts.max() + 1e-9]
        if len(fed) != 1:
            raise ConfigError(f"{ctx.case.file}: interfaces.{w.uniface.name}.fields.{w.field}: data from"
                              f" {w.config.source!r} spans [{pts.min():g}, {pts.max():g}], which must cover exactly"
                              f" one side of domain {ctx.domain!r} with bc = 'interface' (it covers {len(fed)})")
        open_sides.discard(fed[0])
        links.setdefault(w.uniface.name, (w.uniface, []))[1].append((w.field, w.config, fed[0]))
    # every side is fed: at least as many fields as sides (config.check), each feeding a side of its own
    return list(links.values())
