"""The spectral channel program: Chebyshev collocation of start-up Couette / Poiseuille flow.

The coupled channel program itself (ports u, u_bottom, u_top; exchanges; metrics) is
couplet.solvers.common.channel, shared with the FDM channel; this module gives it the Chebyshev
discretisation and the spectral schedule (dt = params.dt, else run.dt_comm, else t_end / 10, shrunk
to divide t_end; run.dt_comm a whole number of steps).
"""
from __future__ import annotations

from couplet.solvers.common.channel import run_channel

from .channel import ChebyshevChannel
from .config import schedule


def run(ctx) -> dict:
    p = ctx.params
    sched = schedule(p, ctx.run, ctx.case.file, f"domains.{ctx.domain}.params.dt")
    return run_channel(ctx, p, ChebyshevChannel(p.n, p.L, p.nu, sched.dt, p.scheme), sched)
