"""Adaptive against fixed communication intervals: exchanges (cost) against coupling error.

    python scripts/adaptive_dt_comm.py [--out DIR]

Runs heat-1d-schwarz-overlap with extrapolating temporal samplers (each side reads the other's latest
two exchanges, extrapolated to its own time) for fixed run.dt_comm and for adaptive intervals
(run.dt_comm_tol, with run.dt_comm = 0.005 as the upper bound), and a reference run that exchanges
every step (an adaptive interval held at one step, so the same
time steps as every variant). The coupling error is max |u - u_ref| over both domains'
final profiles; the cost is the number of exchanges (the larger of the two domains) and the compute
time without start-up. Prints one table row per run.
"""
from __future__ import annotations

import argparse
import tempfile
from pathlib import Path

import h5py
import numpy as np

from couplet.run.launch import run_case

CASE = "heat-1d-schwarz-overlap"
EXTRAPOLATE = [f'interfaces.overlap.fields.u_{s}.temporal={{kind = "extrapolate"}}' for s in ("left", "right")]
VARIANTS = ([("fixed", f"dt_comm={h:g}", EXTRAPOLATE + [f"run.dt_comm={h}"]) for h in (0.005, 0.0025, 0.00125, 0.000625)]
            + [("adaptive", f"tol={tol:g}", EXTRAPOLATE + ["run.dt_comm=0.005", f"run.dt_comm_tol={tol}"])
               for tol in (1e-3, 1e-4, 1e-5, 1e-6)])


# the reference exchanges every step: an adaptive interval held at one step (same dt as every variant)
EVERY_STEP = EXTRAPOLATE + ["run.dt_comm=0.005", "run.dt_comm_tol=1e-30"]


def final_u(run: Path, domain: str) -> np.ndarray:
    with h5py.File(run / domain / "fields.h5", "r") as f:
        return f["profile/u"][()]


def coupling_error(run: Path, ref: Path) -> float:
    return max(float(np.max(np.abs(final_u(run, d) - final_u(ref, d)))) for d in ("left", "right"))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default=None)
    out = Path(parser.parse_args().out or tempfile.mkdtemp(prefix="adaptive-"))
    ref = out / "reference"
    summary = run_case(CASE, out=ref, quiet=True, overrides=EVERY_STEP)
    assert summary["status"] == "ok", summary["error"]
    print(f"{'kind':9} {'setting':14} {'exchanges':>9} {'coupling error':>15} {'compute s':>9}")
    for kind, label, overrides in VARIANTS:
        run = out / f"{kind}-{label}"
        s = run_case(CASE, out=run, quiet=True, overrides=overrides)
        assert s["status"] == "ok", s["error"]
        compute = max(d["wall_s"] - d["startup_s"] for d in s["domains"].values())
        print(f"{kind:9} {label:14} {int(s['metrics']['exchanges']):9d} {coupling_error(run, ref):15.3e} {compute:9.2f}")


if __name__ == "__main__":
    main()
