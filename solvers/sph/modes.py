"""Fourier modes of an SDPD fluid (a fully periodic 3D box with thermal noise) for the fluctuation ACFs.

The SPH program's hook to the shared fluctuation library (`couplet.solvers.particles.fluctuations`,
`fluctuation_report`): every `modes_every` steps after run.t_equil the modes rho(k), g(k) of the
own fluid particles, summed over the ranks; at the end the ACFs, fits and equal-time variances
(modes.h5, modes.png) and the metrics, named as the DPD program names them (nu_fit, c_T_fit,
Gamma_T_fit, zeta_fit, variance_error, ...; fluctuation_report.analyse).

SDPD's transport coefficients are inputs, so the references are analytic: nu = eta / rho0, and
from the Espanol-Revenga friction (longitudinal viscosity 4/3 eta, physics.py) zeta = 0 and
Gamma_T = 2 nu / 3 (isothermal: no energy equation). The isothermal sound speed is the EOS's
sqrt(dp/drho) plus the particles' kinetic pressure rho kT / m: c_T^2 = dp/drho + kT / m
(`reference`).
"""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from couplet.solvers.particles import fluctuation_report
from couplet.solvers.particles.fluctuations import ModeSampler, box_wavevectors

from .physics import FLUID


def reference(problem, mass: float) -> dict:
    """Analytic nu, zeta, Gamma_T and isothermal c_T of the SDPD fluid at rho0 (module doc)."""
    dpdrho = problem.c ** 2            # Tait: p0 gamma / rho0 at rho0 (at every density when gamma = 1)
    nu = problem.eta / problem.rho0
    return {"nu": nu, "zeta": 0.0, "Gamma_T": 2.0 * nu / 3.0, "c_T": math.sqrt(dpdrho + problem.kT / mass)}


class SphModes:
    """On-the-fly mode sampling of one SPH system (all ranks call `sample` in lockstep)."""

    def __init__(self, params, system, n_equil: int):
        self.p, self.sys, self.n_equil = params, system, int(n_equil)
        self.sampler = ModeSampler(box_wavevectors(params.problem.box, params.modes_k), system.decomp.allreduce)

    def sample(self, n: int) -> None:
        if n <= self.n_equil or n % self.p.modes_every:
            return
        s = self.sys
        rows = s.fluid_rows(FLUID)
        x = np.zeros((len(rows), 3))
        x[:, :s.dim] = s.physical(rows)
        self.sampler.sample(x, s.p.v[rows], s.fluid.mass)

    def finish(self, out, rank: int) -> dict:
        """Metrics (every rank holds the summed modes); files on rank 0."""
        p, fl = self.p, self.sys.fluid
        series = self.sampler.series
        if not len(series):
            return {}
        ref = reference(p.problem, fl.mass)
        rep = fluctuation_report.analyse(series, p.modes_every * self.sys.dt, p.modes_max_lag, p.modes_blocks,
                                         p.problem.kT, gamma0=ref["Gamma_T"], rho=p.problem.rho0)
        if rank == 0:
            out = Path(out)
            fluctuation_report.write_h5(out / "modes.h5", rep, series)
            fluctuation_report.plot(out / "modes.png", rep, ref["nu"], ref["c_T"])
        m = rep["metrics"]
        return {**m, "nu_fit": m["nu_k1"], "nu_fit_err": m["nu_k1_err"], "c_T_fit": m["c_T_k1"],
                "c_T_fit_err": m["c_T_k1_err"], "Gamma_T_fit": m["Gamma_T_k1"], "Gamma_T_fit_err": m["Gamma_T_k1_err"],
                "zeta_fit": m["zeta_k1"], "zeta_fit_err": m["zeta_k1_err"], "nu_input": ref["nu"],
                "c_T_input": ref["c_T"], "modes_s": self.sampler.seconds}
