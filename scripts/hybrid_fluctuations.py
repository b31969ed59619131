"""Fluctuations in the examined region of a hybrid DPD + FDM run, against a periodic DPD run.

    python scripts/hybrid_fluctuations.py --out DIR [--t-end 1440] [--box 6] [--every 5] [--lag 8]
                                          [--methods relaxation,maxwell_buffer,flux,least_constraint] [--set KEY=VALUE ...] [--truncation] [--reuse]

For each constraint method, `couplet run hybrid-couette-dpd-fdm` with the opt-in slab modes
(coupling.modes_every: the transverse ACF C(t) of delta v_x at k = (0, 0, 2 pi n / L_z), n = 1, 2,
in every 1-wide cell of the DPD region, through particles/slab_modes.py), and one periodic DPD run
of the same fluid and cross-section sampled in the same 1-wide slabs (the reference: a slab mode's
ACF is not exp(-nu k^2 t) alone, the slab's finite width adds k_y parts). Per method, cell and wave
vector: the RMS of C_hybrid(t) - C_ref(t) over two decay times (the lags until C_ref < e^-2), against the gap between the cell's
top and the constraint layer (negative: the cell is the layer). With --truncation also the truncated
region alone (no constraint, no continuum, at rest: `truncation_only`), which separates the
truncation's share of the deviation from the constraint's. Its noise floor is the RMS of the
two block errors. The cell at the frozen bottom wall deviates too (its no-slip intrudes as a
constraint does): it is marked, not a gap result. Writes DIR/fluctuations.json, DIR/fluctuations.md (the table), DIR/fluctuations.png.
"""
from __future__ import annotations

import argparse
import dataclasses
import json
import subprocess
import sys
from pathlib import Path

import h5py
import numpy as np

from couplet.run.case import load_case
from couplet.solvers.particles.slab_modes import SlabModeSampler, analyse_slabs

CASE = "hybrid-couette-dpd-fdm"
METHODS = ("relaxation", "maxwell_buffer", "flux", "least_constraint")


def case_sets(box: float, t_end: float, every: int, lag: float) -> list[str]:
    """The case with an L_x = L_z = box cross-section, the run length and the slab modes switched on."""
    return [f"domains.dpd.params.box=[{box}, 11.0, {box}]", f"run.t_end={t_end}", f"coupling.modes_every={every}",
            f"coupling.modes_lag={lag}"]


def reference(sets: list[str], height: float, t_run: float, every: int, lag: float, seed: int = 11) -> dict:
    """The periodic DPD run of the case's fluid (box L_x x height x L_z), slabs of the case's cell width
    across y; the ACFs averaged over the (equivalent) slabs, their error the block errors / sqrt(slabs)."""
    from couplet.solvers.dpd.simulation import DPDSimulation

    P = load_case(CASE, sets).domains["dpd"].params
    box = (P.box[0], height, P.box[2])
    Q = dataclasses.replace(P, box=box, walls=False, wall_velocity=(0.0, 0.0), body_force=0.0,
                            coupling=dataclasses.replace(P.coupling, constraint="none", modes_every=0), grid=None)
    sim = DPDSimulation(Q, None, seed=seed)
    width = P.coupling.bin
    sampler = SlabModeSampler([[0.0, 0.0, 2.0 * np.pi * n / box[2]] for n in P.coupling.modes],
                              np.arange(0.0, height + 1e-9, width), axis=1)
    for _ in range(int(round(20.0 / P.dt))):      # from the random start to equilibrium
        sim.step()
    for s in range(int(round(t_run / P.dt))):
        sim.step()
        if (s + 1) % every == 0:
            p = sim.system.p
            sampler.sample(p.x[: p.n_local] % np.array(box), p.v[: p.n_local], P.mass)
    rep = analyse_slabs(sampler, every * P.dt, lag)
    acf = np.array([sl["T2_acf"] for sl in rep["slabs"]])            # [slab, k, lag]
    err = np.array([sl["T2_err"] for sl in rep["slabs"]])
    return {"t": rep["slabs"][0]["t"], "acf": acf.mean(0), "err": np.sqrt((err ** 2).mean(0) / len(acf)), "k": rep["k"]}


def truncation_only(sets: list[str], t_run: float, every: int, lag: float, seed: int = 1) -> dict:
    """The case's DPD region, wall and truncation line (specular reflection, F_w from the measured g(r),
    the adaptive slab force iterated over coupling.t_equil as in the hybrid) with no constraint and no
    continuum, at rest: the truncation's own share of the deviation (the layer's particles keep their
    own dynamics; only the fluid beyond the line is missing). The same cells and ACFs as a hybrid run."""
    from couplet.solvers.dpd import measure
    from couplet.solvers.dpd.hybrid import make_truncation
    from couplet.solvers.dpd.simulation import DPDSimulation

    P = load_case(CASE, sets).domains["dpd"].params
    lines, _ = make_truncation(P, seed)
    sim = DPDSimulation(P, None, seed=seed, truncation=lines)
    sim.stress_profiles = False
    n_eq = int(round(P.coupling.t_equil / P.dt))
    m = measure.Measurements(sim, n_eq + 1, n_eq)
    for _ in range(n_eq):
        sim.step()
        m.after_step()
    y_lo, y_hi = sim.walls.y_lo, sim.walls.y_hi
    nb = max(1, int(round((y_hi - y_lo) / P.coupling.bin)))
    sampler = SlabModeSampler([[0.0, 0.0, 2.0 * np.pi * n / P.box[2]] for n in P.coupling.modes],
                              np.linspace(y_lo, y_hi, nb + 1), axis=1)
    for s in range(int(round(t_run / P.dt))):
        sim.step()
        if (s + 1) % every == 0:
            p = sim.system.p
            fluid = p.type[: p.n_local] < sim.n_fluid
            sampler.sample(p.x[: p.n_local][fluid], p.v[: p.n_local][fluid], P.mass)
    rep = analyse_slabs(sampler, every * P.dt, lag)
    return {"edges": np.array([sl["edges"] for sl in rep["slabs"]]) - y_lo, "t": rep["slabs"][0]["t"],
            "acf": np.array([sl["T2_acf"] for sl in rep["slabs"]]), "err": np.array([sl["T2_err"] for sl in rep["slabs"]])}


def read_hybrid(path: Path, y_lo: float) -> dict:
    """A hybrid run's slab_modes.h5, its cells in case coordinates (the engine's y less y_lo)."""
    with h5py.File(path, "r") as f:
        slabs = sorted((k for k in f if k.startswith("slab")), key=lambda k: int(k[4:]))
        edges = np.array([f[s]["edges"][()] for s in slabs]) - y_lo
        acf = np.array([f[s]["T2_acf"][()] for s in slabs])
        err = np.array([f[s]["T2_err"][()] for s in slabs])
        t = f[slabs[0]]["t"][()]
    return {"edges": edges, "acf": acf, "err": err, "t": t}


def window(c_ref) -> int:
    """The lags compared: up to two decay times of the reference (its first lag below e^-2), all if it never is."""
    below = np.flatnonzero(c_ref < np.exp(-2.0))
    return int(below[0]) + 1 if len(below) else len(c_ref)


def rms_table(hyb: dict, ref: dict, layer_bottom: float, wall_below: bool = True) -> list[dict]:
    """Per cell (nearest the layer first): gap, whether it touches the bottom wall (whose no-slip
    intrudes as a constraint does), and per wave vector the RMS deviation and its noise floor."""
    rows = []
    for s in range(len(hyb["acf"]) - 1, -1, -1):
        lo, hi = hyb["edges"][s]
        row = {"cell": [float(lo), float(hi)], "gap": float(layer_bottom - hi), "wall": bool(wall_below and s == 0)}
        for q in range(len(ref["k"])):
            w = window(ref["acf"][q])
            d = (hyb["acf"][s, q] - ref["acf"][q])[:w]
            row[f"rms_k{q + 1}"] = float(np.sqrt(np.mean(d ** 2)))
            row[f"floor_k{q + 1}"] = float(np.sqrt(np.mean(hyb["err"][s, q, :w] ** 2 + ref["err"][q, :w] ** 2)))
        rows.append(row)
    return rows


def run_method(out: Path, method: str, sets: list[str], seed: int) -> Path:
    args = [sys.executable, "-m", "couplet.cli", "run", CASE, "--out", str(out / method),
            "--set", f"coupling.constraint={method}", "--set", f"run.seed={seed}"]
    for s in sets:
        args += ["--set", s]
    subprocess.run(args, check=False, capture_output=True, timeout=3600)     # the mean checks may fail: not ours
    path = out / method / "dpd" / "slab_modes.h5"
    if not path.exists():
        raise RuntimeError(f"{method}: no {path} (see {out / method})")
    return path


def markdown(results: dict, nk: int) -> str:
    head = "| method | cell | gap | " + " | ".join(f"RMS k{q + 1} (floor)" for q in range(nk)) + " |"
    lines = [head, "|" + "---|" * (3 + nk)]
    for method, rows in results.items():
        for r in rows:
            gap = "layer" if r["gap"] < 0 else f"{r['gap']:g}" + (" (wall cell)" if r["wall"] else "")
            vals = " | ".join(f"{r[f'rms_k{q + 1}']:.3f} ({r[f'floor_k{q + 1}']:.3f})" for q in range(nk))
            lines.append(f"| {method} | [{r['cell'][0]:g}, {r['cell'][1]:g}) | {gap} | {vals} |")
    return "\n".join(lines) + "\n"


def plot(path: Path, results: dict, hybrids: dict, ref: dict, layer_bottom: float) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    nk = len(ref["k"])
    fig, axes = plt.subplots(1, nk + 1, figsize=(4.2 * (nk + 1), 3.4))
    for i, (method, rows) in enumerate(results.items()):
        fluid = [r for r in rows if not r["wall"]]
        gaps = np.array([r["gap"] for r in fluid])
        for q in range(nk):
            axes[q].plot(gaps, [r[f"rms_k{q + 1}"] for r in fluid], "o-", color=f"C{i}", label=method)
            axes[q].plot(gaps, [r[f"floor_k{q + 1}"] for r in fluid], ":", color=f"C{i}", lw=0.8)
            for r in rows:
                if r["wall"]:
                    axes[q].plot(r["gap"], r[f"rms_k{q + 1}"], "x", color=f"C{i}")
    for q in range(nk):
        axes[q].set(xlabel="gap from the constraint layer (cell top to layer)", ylabel="RMS(C - C_ref)",
                    title=f"k = 2 pi {q + 1} / L_z (dotted: noise floor; x: the cell at the wall)")
        axes[q].axvline(0, color="0.7", lw=0.5)
        axes[q].legend(fontsize=7)
    ax = axes[-1]
    for i, (method, h) in enumerate(hybrids.items()):
        s = int(np.argmin(np.abs(h["edges"][:, 1] - layer_bottom)))     # the cell just below the layer (gap 0)
        ax.plot(h["t"], h["acf"][s, 0], color=f"C{i}", lw=1, label=f"{method}, gap 0")
    ax.plot(ref["t"], ref["acf"][0], "k--", lw=1, label="periodic DPD")
    ax.set(xlabel="t", ylabel="C_T2(t), k1", title="next to the layer")
    ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


def main(argv=None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--out", required=True, type=Path)
    ap.add_argument("--t-end", type=float, default=1440.0)
    ap.add_argument("--box", type=float, default=6.0)
    ap.add_argument("--every", type=int, default=5)
    ap.add_argument("--lag", type=float, default=8.0)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--methods", default=",".join(METHODS))
    ap.add_argument("--set", action="append", default=[], dest="sets", metavar="KEY=VALUE",
                    help="a further case override (e.g. a shorter region: box, the FDM's y0 and L)")
    ap.add_argument("--truncation", action="store_true",
                    help="also the truncated region with no constraint and no continuum, at rest (truncation_only)")
    ap.add_argument("--reuse", action="store_true", help="take a method's slab_modes.h5 already under --out")
    a = ap.parse_args(argv)
    a.out.mkdir(parents=True, exist_ok=True)
    sets = case_sets(a.box, a.t_end, a.every, a.lag) + a.sets
    P = load_case(CASE, sets).domains["dpd"].params
    region = P.region[1] - P.region[0]
    layer_bottom = region - P.coupling.layer
    ref = reference(sets, region, a.t_end, a.every, a.lag)
    results, hybrids = {}, {}
    if a.truncation:
        hybrids["truncation_only"] = truncation_only(sets, a.t_end, a.every, a.lag)
        results["truncation_only"] = rms_table(hybrids["truncation_only"], ref, layer_bottom,
                                               P.coupling.bottom == "wall")
    for method in a.methods.split(","):
        path = a.out / method / "dpd" / "slab_modes.h5"
        if not (a.reuse and path.exists()):
            path = run_method(a.out, method, sets, a.seed)
        hybrids[method] = read_hybrid(path, P.region[0])
        results[method] = rms_table(hybrids[method], ref, layer_bottom, P.coupling.bottom == "wall")
    (a.out / "fluctuations.json").write_text(json.dumps({"sets": sets, "results": results,
                                                         "reference_acf": ref["acf"].tolist()}, indent=1))
    table = markdown(results, len(ref["k"]))
    (a.out / "fluctuations.md").write_text(table)
    plot(a.out / "fluctuations.png", results, hybrids, ref, layer_bottom)
    print(table)
    return results


if __name__ == "__main__":
    main()
