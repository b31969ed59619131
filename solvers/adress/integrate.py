"""Time stepping of an AdresSystem: velocity Verlet (NVE, H-AdResS) or BAOAB Langevin (force AdResS).

BAOAB (Leimkuhler & Matthews, Appl. Math. Res. Express 2013, 34): half kick, half drift, the exact
Ornstein-Uhlenbeck step v <- c v + sqrt((1 - c^2) kT / m) xi with c = exp(-gamma dt), half drift,
forces, half kick. With gamma = 0 (or thermostat off) it is velocity Verlet.
"""
from __future__ import annotations

import numpy as np


class Integrator:
    def __init__(self, system, v, dt: float, kT: float, gamma: float, rng):
        self.s = system
        self.v = np.array(v, float)
        self.dt = float(dt)
        self.kT = float(kT)
        self.gamma = float(gamma)
        self.rng = rng
        self.inv_m = 1.0 / system.mass[:, None]
        self.s.forces()
        self.step_count = 0

    def run(self, n: int, thermostat: bool, on_step=None) -> None:
        s, v, dt, inv_m = self.s, self.v, self.dt, self.inv_m
        c = np.exp(-self.gamma * dt)
        noise = np.sqrt((1.0 - c * c) * self.kT * inv_m)
        for _ in range(n):
            v += 0.5 * dt * s.f * inv_m
            if thermostat:
                s.x += 0.5 * dt * v
                v *= c
                v += noise * self.rng.standard_normal(v.shape)
                s.x += 0.5 * dt * v
            else:
                s.x += dt * v
            s.forces()
            v += 0.5 * dt * s.f * inv_m
            self.step_count += 1
            if on_step is not None:
                on_step(self)

    def kinetic(self) -> float:
        return 0.5 * float((self.s.mass[:, None] * self.v ** 2).sum())

    def total_energy(self) -> float:
        return self.kinetic() + self.s.potential()
