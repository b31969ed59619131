"""The FEM solver program: run(ctx) for one domain of a case (single domain or one DDM sub-domain).

role "none":       Poisson solve or heat time stepping on this domain; errors against `exact` if given.
role "schwarz":    one side of overlapping Schwarz (ddm.schwarz); "robin": one side of Robin-Robin.
role "dirichlet" / "neumann": one participant of the partitioned heat equation (heat_dn).
"""
from __future__ import annotations

import math

import numpy as np

from couplet.solvers.common.params import as_dict
from couplet.interface.errors import ConfigError

from couplet.interface.algorithms import ConvergenceMonitor

from .exchange import Exchange
from .expr import Expression
from .mesh import rectangle
from .problem import BC, Discretization, ScalarFEM, ThetaStepper, solve_steady


def run(ctx) -> dict:
    p = ctx.params
    where = f"{ctx.case.file}: domains.{ctx.domain}"
    if ctx.size != 1:
        raise ConfigError(f"{where}.ranks: the FEM solver runs on 1 rank, got {ctx.size}")
    role = p.coupling.role
    if role == "none":
        return run_single(ctx)
    uniface, fields = _interface(ctx, where)
    peer = _peer(ctx, uniface, where)
    _check_agree(ctx, peer, where)
    if role in ("schwarz", "robin"):
        return run_split(ctx, Exchange(uniface, fields), peer, where)
    from .heat_dn import run_participant

    return run_participant(ctx, Exchange(uniface, fields), where)


def _interface(ctx, where):
    name = ctx.params.coupling.interface
    if name is None:
        if len(ctx.unifaces) != 1:
            raise ConfigError(f"{where}.params.coupling.interface: this domain has interfaces"
                              f" {sorted(ctx.unifaces)}; name the one to couple through")
        name = next(iter(ctx.unifaces))
    if name not in ctx.unifaces:
        raise ConfigError(f"{where}.params.coupling.interface: {name!r} is not an interface of this domain;"
                          f" it has {sorted(ctx.unifaces)}")
    return ctx.unifaces[name], ctx.fields(name)


def _peer(ctx, uniface, where) -> str:
    return uniface.peer_domain


def _check_agree(ctx, peer: str, where: str) -> None:
    """Both programs of a coupled pair must agree on the shared settings."""
    mine, theirs = ctx.params, ctx.peer_params(peer)
    if theirs is None:
        raise ConfigError(f"{where}: the peer domain {peer!r} is not a FEM domain")
    shared = ["problem", "coupling.tolerance", "coupling.max_iterations", "coupling.acceleration"]
    if mine.coupling.role in ("schwarz", "robin"):
        shared += ["order", "kappa", "mesh", "boundary", "source", "exact", "coupling.method", "coupling.split",
                   "coupling.overlap", "coupling.gamma1", "coupling.gamma2"]
    roles = {mine.coupling.role, theirs.coupling.role}
    ok_roles = roles in ({"dirichlet", "neumann"}, {"schwarz"}, {"robin"})
    if not ok_roles:
        raise ConfigError(f"{where}.params.coupling.role: {mine.coupling.role!r} cannot couple with peer"
                          f" {peer!r} of role {theirs.coupling.role!r}")
    if mine.coupling.role in ("schwarz", "robin") and mine.coupling.side == theirs.coupling.side:
        raise ConfigError(f"{where}.params.coupling.side: both {ctx.domain!r} and {peer!r} are the"
                          f" {mine.coupling.side!r} side")
    for key in shared:
        a, b = as_dict(_get(mine, key)), as_dict(_get(theirs, key))
        if a != b:
            raise ConfigError(f"{where}.params.{key}: {a!r} differs from domain {peer!r}'s {b!r};"
                              " both sides of the coupling need the same value")


def _get(obj, dotted: str):
    for part in dotted.split("."):
        obj = getattr(obj, part)
    return obj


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


def time_grid(ctx, dt: float | None) -> tuple[float, int]:
    t_end = ctx.run.t_end
    dt = dt or ctx.run.dt_comm or t_end / 10
    n = max(1, math.ceil(t_end / dt - 1e-9))
    return t_end / n, n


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
        dt, steps = time_grid(ctx, p.time.dt)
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
    try:
        split = Split.make(p.mesh.x, p.mesh.nx, c.split, c.overlap if c.role == "schwarz" else 0.0)
    except ValueError as exc:
        raise ConfigError(f"{where}.params.coupling: {exc}") from None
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
