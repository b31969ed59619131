"""Partitioned heat equation, Dirichlet-Neumann, implicit coupling per time window (one FEM program each).

The Dirichlet participant takes the interface temperature T as Dirichlet data and returns its consistent
outward heat flux q = kappa du/dn (field `heat_flux`); the Neumann participant takes kappa du/dn = -q (its
outward normal is the opposite one) and returns its interface temperature (field `temperature`). The
fixed-point map is T -> H(T) = Neumann(Dirichlet(T)); the Dirichlet participant drives the iteration with
an accelerator from couplet.interface.algorithms ("fixed" | "aitken" | "iqn-ils") and decides convergence.

Protocol over one interface: the Dirichlet side commits iteration k of the window ending at t as
commit(t, iteration=k) (k = 1, 2, ... in each window); the Neumann side learns the next stamp with
next_commit and answers with the same stamp. Every Dirichlet message holds `heat_flux` and the scalar
`converged`: 1 = the Neumann side's last solve is accepted (and this flux starts the next window), 0 =
repeat the window with this flux. The Neumann side answers each flux with `temperature`. After the last
window the Dirichlet side sends one closing message (the last window's t, next iteration) with
converged = 1. The Neumann side rolls back to its window checkpoint (interface.algorithms.Checkpoint)
before each repetition; the Dirichlet side stops on interface.algorithms.ConvergenceMonitor.
"""
from __future__ import annotations

import math

import numpy as np

from couplet.interface.algorithms import Checkpoint, ConvergenceMonitor, relative_residual

from .config import dn_schedule
from .exchange import Exchange
from .expr import Expression
from .mesh import rectangle
from .problem import BC, Discretization, ScalarFEM, ThetaStepper


class Participant:
    """State (u, t) and one implicit-Euler step of one side; `art` is its coupled boundary."""

    def __init__(self, p, dt: float):
        ex = {k: Expression(v, p.problem) for k, v in p.expressions().items()}
        m = p.mesh
        self.fem = ScalarFEM(rectangle(m.kind, m.x, m.nx, m.y, m.ny), m.kind, p.order, p.kappa)
        self.art = next(n for n, b in p.boundary.items() if b.kind == "interface")
        bcs = {n: BC(b.kind, ex.get(f"boundary.{n}.value"), b.coefficient) for n, b in p.boundary.items()
               if b.kind != "interface"}
        bcs[self.art] = BC("dirichlet" if p.coupling.role == "dirichlet" else "neumann")
        self.disc = Discretization(self.fem, bcs, ex["source"])
        self.stepper = ThetaStepper(self.disc, dt, 1.0)
        self.exact = ex.get("exact")
        self.u = self.fem.interpolate(ex["initial"], 0.0)
        self.t = 0.0
        self.dofs = self.disc.supplied_dofs(self.art)         # where the coupled data enter
        self.points = self.fem.points(self.dofs)
        self.trace_dofs = self.fem.dofs(self.art)              # the whole interface (corners included)
        self.trace_points = self.fem.points(self.trace_dofs)

    def solve(self, data: np.ndarray) -> np.ndarray:
        return self.stepper.step(self.u, self.t, {self.art: data})

    def flux(self, u1: np.ndarray, data: np.ndarray) -> np.ndarray:
        """Consistent outward flux density on the whole interface after the step to u1."""
        r = self.stepper.reaction(u1, self.u, self.t, {self.art: data})
        return self.disc.trace_flux(self.art, r)

    def heat_out(self, flux: np.ndarray) -> float:
        """Heat that left through the interface in one step, -dt int kappa du/dn ds, from the outward
        flux density at the trace DOFs (int through the boundary mass matrix)."""
        Mg = self.fem.boundary_mass(self.art)[self.trace_dofs][:, self.trace_dofs]
        return -self.stepper.dt * float(np.sum(Mg @ flux))

    def error(self) -> float:
        return float(np.max(np.abs(self.u - self.fem.interpolate(self.exact, self.t)))) if self.exact else math.nan

    def l2_error(self) -> float:
        if not self.exact:
            return math.nan
        return self.fem.errors(self.u, self.exact, self.t)["l2"]


def make_accelerator(c):
    """The configured accelerator of couplet.interface.algorithms, given the parameters it takes."""
    from couplet.interface.algorithms import ALGORITHMS

    kwargs = {"fixed": {"omega": c.relaxation}, "aitken": {"omega0": c.relaxation},
              "iqn-ils": {"omega0": c.relaxation, "reuse": c.reuse}}[c.acceleration]
    return ALGORITHMS[c.acceleration](**kwargs)


def run_participant(ctx, link: Exchange, where: str) -> dict:
    p = ctx.params
    sched = dn_schedule(p, ctx.run, ctx.case.file, f"domains.{ctx.domain}.params.time.dt")   # checked at load
    windows = sched.steps
    part = Participant(p, sched.dt)   # the fields heat_flux and temperature: required ports (config.ports)
    ctx.started()
    if p.coupling.role == "dirichlet":
        return _dirichlet(ctx, link, part, windows)
    return _neumann(ctx, link, part, windows)


def _dirichlet(ctx, link: Exchange, part: Participant, windows: int) -> dict:
    c = ctx.params.coupling
    acc = make_accelerator(c)
    x = part.u[part.dofs].copy()              # interface temperature guess: the initial trace
    iterations, max_error = [], part.error()
    accepted = 1.0
    t_w = k = 0
    for w in range(1, windows + 1):
        acc.new_window()
        t_w = part.t + part.stepper.dt            # the window's end: the stamp of its iterations
        monitor = ConvergenceMonitor(f"case {ctx.case.name}: domain {ctx.domain}: Dirichlet-Neumann with"
                                     f" {c.acceleration}, window {w} (t = {t_w:g})",
                                     c.tolerance, c.max_iterations, stall=25)
        k = 0
        while True:
            k += 1
            u1 = part.solve(x)
            q = part.flux(u1, x)
            link.push("heat_flux", part.trace_points, q)
            link.push_scalar("converged", accepted)
            link.commit(t_w, k)
            fx = link.fetch("temperature", part.points, t_w, k)
            if monitor.check(relative_residual(x, fx)):
                break
            x = acc.update(x, fx)
            accepted = 0.0
        link.uniface.forget(part.t)               # the window before is done with
        iterations.append(monitor.iterations)
        part.u, part.t = u1, part.t + part.stepper.dt
        ctx.audit(link.uniface.name, "heat", part.t, part.heat_out(q))     # the accepted window's flux
        x = fx.copy()
        accepted = 1.0
        max_error = max(max_error, part.error())
        ctx.progress(part.t, w)
    link.push("heat_flux", part.trace_points, np.zeros(part.trace_dofs.size))   # closing message
    link.push_scalar("converged", 1.0)
    link.commit(t_w, k + 1)
    return _metrics(part, iterations, max_error)


def _neumann(ctx, link: Exchange, part: Participant, windows: int) -> dict:
    cp = Checkpoint(part, ["u", "t"])
    cp.save()
    iterations, max_error, solves = [], part.error(), 0
    pending = None
    t, k = 0.0, 0
    while True:
        t_next, k = link.uniface.next_commit(t, k)    # the same window again, or the next one
        if t_next > t:
            link.uniface.forget(t)
        t = t_next
        accepted = link.scalar("converged", t, k) == 1.0
        if accepted and pending is not None:
            part.u, part.t = pending, part.t + part.stepper.dt
            ctx.audit(link.uniface.name, "heat", part.t, part.heat_out(data))   # the flux it solved with
            cp.save()
            iterations.append(solves)
            solves = 0
            max_error = max(max_error, part.error())
            ctx.progress(part.t, len(iterations))
            if len(iterations) == windows:
                break
        else:
            cp.restore()
        q = link.fetch("heat_flux", part.trace_points, t, k)
        data = np.zeros(part.trace_dofs.size)
        data[:] = -q                         # outward normal of the Neumann side is the opposite one
        pending = part.solve(data)
        solves += 1
        link.push("temperature", part.trace_points, pending[part.trace_dofs])
        link.commit(t, k)
    return _metrics(part, iterations, max_error)


def _metrics(part: Participant, iterations: list[int], max_error: float) -> dict:
    return {"max_error": max_error, "l2_error": part.l2_error(), "mean_iterations": float(np.mean(iterations)),
            "max_iterations": int(max(iterations)), "windows": len(iterations)}
