"""Parameters of the Chebyshev channel solver program (validated at case load)."""
from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

from couplet.solvers.common.params import require


@dataclass
class Params:
    """u_t = nu u_yy + forcing on 0 < y < L from rest, walls u(0) = u_bottom, u(L) = u_top (Couette:
    u_top = U; Poiseuille: forcing = -dp/dx / rho). A wall whose value a peer sends (field `u_bottom` or
    `u_top` of an interface of this domain) takes it from the interface every exchange instead."""

    n: int = 24                        # polynomial degree: n + 1 Gauss-Lobatto points
    L: float = 1.0
    nu: float = 1.0
    u_bottom: float = 0.0
    u_top: float = 1.0
    forcing: float = 0.0
    scheme: Literal["exp", "cn"] = "exp"   # exact exponential integrator or Crank-Nicolson
    dt: float | None = None            # default: run.dt_comm, else t_end / 10
    probe: float | None = None         # report u at this height (metric u_probe)

    def __post_init__(self):
        require(2 <= self.n <= 512, "n", f"must be in [2, 512], got {self.n}")
        require(self.L > 0, "L", f"must be > 0, got {self.L}")
        require(self.nu > 0, "nu", f"must be > 0, got {self.nu}")
        require(self.dt is None or self.dt > 0, "dt", f"must be > 0, got {self.dt}")
        require(self.probe is None or 0 <= self.probe <= self.L, "probe",
                f"must lie in [0, L = {self.L}], got {self.probe}")


SUPPORTS_UNITS = True     # runs in its own units under [domains.D.units] (solvers/common/units.py)


def fluid_properties(params: Params) -> dict:
    return {"nu": params.nu}


def ports(params: Params) -> list:
    from couplet.solvers.common.channel import channel_ports

    return channel_ports()


def schedule(p: Params, run, file: str, dt_key: str):
    """dt = params.dt, else run.dt_comm, else t_end / 10, shrunk to divide t_end."""
    from couplet.solvers.common.schedule import Schedule

    return Schedule.make(run.t_end, p.dt or run.dt_comm or run.t_end / 10, run.dt_comm, fit="end",
                         where=file, dt_key=dt_key)


def check(case, domain: str) -> None:
    """What the program would refuse after launch: more than one rank, a schedule that does not fit."""
    from couplet.interface.errors import ConfigError

    dom = case.domains[domain]
    if dom.ranks != 1:
        raise ConfigError(f"{case.file}: domains.{domain}.ranks: the spectral solver runs on 1 rank, got {dom.ranks}")
    schedule(dom.params, case.run, case.file, f"domains.{domain}.params.dt")
