"""A third-party program: the right half of the 1D heat problem of cases/heat-1d-split, in plain numpy.

It replaces couplet's own FDM program for the domain `right` (examples/heat-ftcs/case.toml) and
follows the program contract of couplet.run.program: a Params dataclass, a run(ctx) function that
returns the metrics, and couplet.run.program.main under the __main__ guard.

The exchange is the one of heat-1d-split: every step, push this domain's interior nodes as `u_right`
and commit t; fetch `u_left` at this domain's first node x[0] (the left program's last interior node).
"""
import math
from dataclasses import dataclass

import numpy as np

from couplet.run.program import main, require


@dataclass
class Params:
    D: float = 1.0                 # diffusivity
    x: tuple[float, float] = (0.5, 1.0)
    nx: int = 32                   # cells; nodes x[0] .. x[nx]
    cfl: float = 0.4               # dt = cfl dx^2 / D (explicit stability needs cfl <= 0.5)
    L: float = 1.0                 # the whole rod [0, L] (for the analytic solution)

    def __post_init__(self):
        require(self.D > 0, "D", f"must be > 0, got {self.D}")
        require(self.nx >= 2, "nx", f"must be >= 2, got {self.nx}")
        require(0 < self.cfl <= 0.5, "cfl", f"must be in (0, 0.5] for a stable explicit step, got {self.cfl}")


def analytic(x, t, D, L):
    k = math.pi / L
    return np.sin(k * x) * np.exp(-D * k * k * t) + 0.5 * np.sin(3 * k * x) * np.exp(-9 * D * k * k * t)


def run(ctx):
    p = ctx.params
    link = ctx.unifaces["split"]                    # opened with the case's timeout and dim = 1
    u_left = ctx.fields("split")["u_left"]          # the samplers case.toml gives the field
    x = np.linspace(p.x[0], p.x[1], p.nx + 1)
    dx = (p.x[1] - p.x[0]) / p.nx
    steps = math.ceil(ctx.run.t_end / (p.cfl * dx * dx / p.D) - 1e-9)
    dt = ctx.run.t_end / steps
    r = p.D * dt / dx**2
    u = analytic(x, 0.0, p.D, p.L)
    u[-1] = 0.0                                     # Dirichlet at x = L
    link.push("u_right", x[1:-1, None], u[1:-1])
    link.commit(0.0)
    ctx.started()                                   # start-up ends here
    t = 0.0
    for n in range(steps):
        u[0] = link.fetch("u_left", x[:1, None], t, u_left.spatial, u_left.temporal)[0]
        link.forget(t - 2 * dt)
        u[1:-1] = u[1:-1] + r * (u[:-2] - 2.0 * u[1:-1] + u[2:])
        t = (n + 1) * dt
        link.push("u_right", x[1:-1, None], u[1:-1])
        link.commit(t)
        ctx.progress(t, n + 1)                      # the launcher's progress line and ETA
    err = u[1:-1] - analytic(x[1:-1], t, p.D, p.L)
    return {"l2_error_right_vs_analytic": math.sqrt(dx * float(np.sum(err**2))), "dt": dt}


if __name__ == "__main__":
    main(run, Params)
