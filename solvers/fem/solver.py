"""The FEM solver program: run(ctx) for one domain of a case (single domain or one DDM sub-domain).

role "none":       Poisson solve or heat time stepping on this domain; errors against `exact` if given.
role "schwarz":    one side of overlapping Schwarz (ddm.schwarz); "robin": one side of Robin-Robin.
role "dirichlet" / "neumann": one participant of the partitioned heat equation (heat_dn).
"""
from __future__ import annotations

import numpy as np

from couplet.solvers.common.ports import wire

from couplet.interface.algorithms import ConvergenceMonitor

from .config import coupling_interface, ports, single_schedule
from .exchange import Exchange
from .expr import Expression
from .mesh import rectangle
from .problem import BC, Discretization, ScalarFEM, ThetaStepper, solve_steady


def run(ctx) -> dict:
    """Ranks, the coupling interface, the peer's role and shared settings are checked at load
    (config.check)."""
    p = ctx.params
    where = f"{ctx.case.file}: domains.{ctx.domain}"
    role = p.coupling.role
    if role == "none":
        return run_single(ctx)
    name = coupling_interface(ctx.case.file, ctx.domain, p, list(ctx.unifaces))
    uniface = ctx.unifaces[name]
    link = Exchange(uniface, {w.field: w.config for ws in wire(ctx, ports(p)).values() for w in ws
                          if w.uniface is uniface})
    if role in ("schwarz", "robin"):
        return run_split(ctx, link, uniface.peer_domain, where)
    from .heat_dn import run_participant

    return run_participant(ctx, link, where)


def _exprs(p):
    return {k: Expression(v, p.problem) for k, v in p.expressions().items()}


def _bcs(p, ex) -> dict[str, BC]:
    return {n: BC(b.kind, ex[f"boundary.{n}.value"], b.coefficient) for n, b in p.boundary.items()}


def _grad_exact(ex_text: str, constants, dim: int):
    """Gradient of the exact solution by central differences of the expression (for H1 errors only)."""
    e = Expression(ex_text, constants)

    def grad(x, t):
        h = 1e-6
        out = []
        for i in range(dim):
            xp, xm = x.copy(), x.copy()
            xp[i] += h
            xm[i] -= h
            out.append((e(xp, t) - e(xm, t)) / (2 * h))
        return np.array(out)
    return grad


def run_single(ctx) -> dict:
    p = ctx.params
    m = p.mesh
    ex = _exprs(p)
    fem = ScalarFEM(rectangle(m.kind, m.x, m.nx, m.y, m.ny), m.kind, p.order, p.kappa)
    disc = Discretization(fem, _bcs(p, ex), ex["source"])
    ctx.started()
    t = 0.0
    if p.equation == "poisson":
        u, _ = solve_steady(disc)
        steps = 1
    else:
        sched = single_schedule(p, ctx.run, ctx.case.file, f"domains.{ctx.domain}.params.time.dt")
        dt, steps = sched.dt, sched.steps
        stepper = ThetaStepper(disc, dt, 1.0 if p.time.scheme == "euler" else 0.5)
        u = fem.interpolate(ex["initial"], 0.0)
        for n in range(steps):
            u = stepper.step(u, t)
            t = (n + 1) * dt
            ctx.progress(t, n + 1)
    ctx.progress(t, steps)
    metrics = {"ndofs": fem.ndofs, "h": (m.x[1] - m.x[0]) / m.nx}
    if "exact" in ex:
        dim = fem.doflocs.shape[0]
        err = fem.errors(u, ex["exact"], t, _grad_exact(p.exact, p.problem, dim))
        metrics.update(l2_error=err["l2"], h1_error=err["h1"],
                       max_error=float(np.max(np.abs(u - fem.interpolate(ex["exact"], t)))))
    save_fields(ctx.out, fem, u, t)
    return metrics


def run_split(ctx, link: Exchange, peer: str, where: str) -> dict:
    from .ddm import Split, SubDomain, compare, robin, schwarz, single_domain

    p = ctx.params
    c = p.coupling
    split = Split.make(p.mesh.x, p.mesh.nx, c.split, c.overlap if c.role == "schwarz" else 0.0)  # checked at load
    art = BC("dirichlet") if c.role == "schwarz" else BC("robin", None, c.gamma1 if c.side == "left" else c.gamma2)
    sub = SubDomain(p, c.side, split, art)
    label = (f"{c.method} Schwarz, overlap {c.overlap:g}" if c.role == "schwarz"
             else f"{c.method} Robin-Robin, gamma1 = {c.gamma1:g}, gamma2 = {c.gamma2:g}")
    hint = ""
    if c.role == "schwarz" and c.overlap == 0:
        hint = "with zero overlap the artificial-boundary values are never corrected: use coupling.overlap > 0"
    if c.role == "robin" and c.gamma1 + c.gamma2 == 0:
        hint = "gamma1 = gamma2 = 0 exchanges fluxes only and never matches the values: use gamma1 + gamma2 > 0"
    monitor = ConvergenceMonitor(f"case {ctx.case.name}: domain {ctx.domain}: {label}", c.tolerance,
                                 c.max_iterations, hint=hint)
    ctx.started()
    if c.role == "schwarz":
        u = schwarz(sub, link, c.method, monitor)
    else:
        u = robin(sub, link, c.method, (c.gamma1, c.gamma2), monitor)
    ctx.progress(ctx.run.t_end, monitor.iterations)
    ref_fem, ref_u = single_domain(p)
    metrics = {"iterations": monitor.iterations, "max_diff_vs_single_domain": compare(sub, u, ref_fem, ref_u),
               "final_measure": monitor.history[-1]}
    if p.exact is not None:
        ex = Expression(p.exact, p.problem)
        metrics["l2_error"] = sub.fem.errors(u, ex)["l2"]
    save_fields(ctx.out, sub.fem, u, 0.0, history=np.array(monitor.history))
    return metrics


def save_fields(out, fem: ScalarFEM, u: np.ndarray, t: float, **extra) -> None:
    """fields.h5: DOF locations (points [n, dim]), values u [n], the mesh (nodes, cells) and extras."""
    import h5py

    with h5py.File(out / "fields.h5", "w") as f:
        f.attrs["time"] = t
        f["points"] = fem.doflocs.T
        f["u"] = u
        f["mesh/nodes"] = fem.mesh.p.T
        f["mesh/cells"] = fem.mesh.t.T
        for k, v in extra.items():
            f[k] = v
