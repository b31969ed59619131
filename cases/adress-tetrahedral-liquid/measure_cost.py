"""Cost per production step of the AdResS case against its atomistic fraction, through `couplet run`.

    python cases/adress-tetrahedral-liquid/measure_cost.py [--repeat 2] [--form symmetric|product]

Runs the case at its size (300 molecules, 30 x 10 x 10) with the atomistic slab d_at and ramps d_hy
below, from all atomistic (d_at = 15: the full-MD reference, same box) down to a thin slab, each a
short run (10 time units Langevin, 10 production), the variants alternated `repeat` times, and prints
the median production wall time per step, its ratio to full MD, and the measured share of atoms in
the atomistic pair loop (atom_fraction) next to the volume share with w > 0, and the time in the
atomistic and the CG pair loops.
"""
import argparse
import json
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

CASE = Path(__file__).resolve().parent
VARIANTS = [(15.0, 5.0), (5.0, 5.0), (2.0, 3.0), (0.5, 2.0)]      # (d_at, d_hy)


def run(d_at, d_hy, form, out):
    thermostat = "none" if form == "symmetric" else "langevin"
    sets = ["run.t_equil=10.0", "run.t_end=20.0", f"domains.adress.params.d_at={d_at}",
            f"domains.adress.params.d_hy={d_hy}", f'domains.adress.params.form="{form}"',
            f'domains.adress.params.thermostat="{thermostat}"', "domains.adress.params.plots=false",
            'domains.adress.params.tf_table=""']     # the shipped table is for d_at = d_hy = 5
    cmd = [sys.executable, "-c", "from couplet.cli import main; main()", "run", str(CASE), "--out", str(out)]
    for s in sets:
        cmd += ["--set", s]
    done = subprocess.run(cmd, capture_output=True, text=True)
    if done.returncode:
        sys.exit(f"{' '.join(cmd)} failed:\n{done.stdout[-2000:]}{done.stderr[-2000:]}")
    m = json.loads((Path(out) / "summary.json").read_text())["metrics"]
    return 1.0 / m["steps_per_s"], m["atom_fraction"], m["atom_loop_ms_per_step"], m["bead_loop_ms_per_step"]


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeat", type=int, default=2)
    ap.add_argument("--form", default="symmetric", choices=["symmetric", "product"])
    args = ap.parse_args()
    times = {v: [] for v in VARIANTS}
    loops = {v: [] for v in VARIANTS}
    frac = {}
    with tempfile.TemporaryDirectory() as tmp:
        for r in range(args.repeat):
            for k, v in enumerate(VARIANTS):
                t, f, a, b = run(*v, args.form, Path(tmp) / f"{r}-{k}")
                times[v].append(t)
                loops[v].append((a, b))
                frac[v] = f
    full = statistics.median(times[VARIANTS[0]])
    print(f"form {args.form}: median of {args.repeat} runs, 2500 production steps each")
    print("d_at  d_hy  w>0 volume  atom_fraction  ms/step  ratio to full MD  atom loop  CG loop (ms/step)")
    for d_at, d_hy in VARIANTS:
        t = statistics.median(times[(d_at, d_hy)])
        vol = min(1.0, 2 * (d_at + d_hy) / 30.0)
        a = statistics.median(x[0] for x in loops[(d_at, d_hy)])
        b = statistics.median(x[1] for x in loops[(d_at, d_hy)])
        print(f"{d_at:4g}  {d_hy:4g}  {vol:10.2f}  {frac[(d_at, d_hy)]:13.2f}  {1e3 * t:7.3f}  {t / full:16.2f}"
              f"  {a:9.3f}  {b:7.3f}")


if __name__ == "__main__":
    main()
