"""The case's [reference] table: its length and velocity scales and, for channel cases, the steady
profile every domain compares its own part of the flow with (case units).

    [reference]
    length = 28.0                     # for Re = velocity length / nu (couplet check)
    velocity = 2.0                    # the velocity scale errors are fractions of
    [reference.profile]               # steady u_x(y): layers of thickness h_i, viscosity eta_i from y = 0
    h = [10.0, 18.0]
    eta = [0.876, 2.628]
    forcing = 0.0                     # body force per unit volume, one value or one per layer
    u_bottom = 0.0
    u_top = 2.0
    [reference.profile.owned]         # the part of the channel each domain answers for (default: all
    dpd = [0.0, 8.0]                  # of its points); an overlap belongs to one of its two domains

A program with a steady profile calls `profile_metrics(ctx, y, times, profiles)` in its own units; it
converts them (ctx.units), averages the last `steady_fraction` of the intervals and reports
`max_profile_error` (max |u - u_ref| / velocity over its owned points; the summary keeps the largest
over the domains: the max over subdomains) and `profile_error_<domain>`.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .analytic import multilayer_channel
from .params import Where, parse, require


@dataclass
class ProfileReference:
    h: list[float]
    eta: list[float]
    forcing: float | list[float] = 0.0
    u_bottom: float = 0.0
    u_top: float = 0.0
    steady_fraction: float = 0.25       # the last part of the coupled run averaged as the steady state
    owned: dict[str, list[float]] = field(default_factory=dict)

    def __post_init__(self):
        require(len(self.h) >= 1 and len(self.h) == len(self.eta), "h", "h and eta need one value per layer")
        require(all(v > 0 for v in list(self.h) + list(self.eta)), "eta", "thicknesses and viscosities must be > 0")
        require(isinstance(self.forcing, float) or len(self.forcing) == len(self.h), "forcing",
                "one value, or one per layer")
        require(0 < self.steady_fraction <= 1, "steady_fraction", f"must be in (0, 1], got {self.steady_fraction}")
        for name, span in self.owned.items():
            require(len(span) == 2 and span[0] < span[1], f"owned.{name}", f"expected [lo, hi], got {span}")

    @property
    def height(self) -> float:
        return float(np.sum(self.h))

    def u(self, y) -> np.ndarray:
        return multilayer_channel(y, self.h, self.eta, self.forcing, self.u_bottom, self.u_top)

    def scale(self, velocity: float | None) -> float:
        """The velocity errors are fractions of: [reference].velocity, else the profile's largest |u|."""
        if velocity is not None:
            return velocity
        return float(np.max(np.abs(self.u(np.linspace(0.0, self.height, 401)))))


@dataclass
class Reference:
    """The [reference] table (case units)."""

    length: float | None = None
    velocity: float | None = None
    profile: ProfileReference | None = None

    def __post_init__(self):
        require(self.length is None or self.length > 0, "length", f"must be > 0, got {self.length}")
        require(self.velocity is None or self.velocity > 0, "velocity", f"must be > 0, got {self.velocity}")


def parse_reference(table, where: Where) -> Reference:
    """[reference] validated (the profile table on its own, so its errors name its keys)."""
    table = dict(table or {})
    profile = table.pop("profile", None)
    ref = parse(Reference, table, where)
    if profile is not None:
        ref.profile = parse(ProfileReference, profile, where.key("profile"))
    return ref


def steady_mean(times, profiles, fraction: float) -> np.ndarray:
    """The mean of the profiles of the last `fraction` of the intervals (at least one)."""
    profiles = np.asarray(profiles, dtype=float)
    n = max(1, int(round(fraction * len(profiles))))
    return profiles[-n:].mean(axis=0)


def profile_metrics(ctx, y, times, profiles) -> dict:
    """max_profile_error and profile_error_<domain> of this domain's steady profile (own units: heights
    y [n], one profile u [n] per interval), or {} where the case gives no [reference.profile]."""
    ref = ctx.case.reference
    if ref.profile is None:
        return {}
    p = ref.profile
    y_case = ctx.units.points_to_case(np.asarray(y, dtype=float)[:, None], 1)[:, 0]
    u_case = steady_mean(times, profiles, p.steady_fraction) * ctx.units.factor("velocity")
    lo, hi = p.owned.get(ctx.domain, (-np.inf, np.inf))
    mine = (y_case >= lo) & (y_case <= hi)
    if not mine.any():
        return {}
    err = float(np.max(np.abs(u_case[mine] - p.u(y_case[mine])))) / p.scale(ref.velocity)
    return {"max_profile_error": err, f"profile_error_{ctx.domain}": err}
