"""Closing-note tables of hybrid particle-continuum runs, from their summary.json files.

    python scripts/hybrid_tables.py RUN_DIR [RUN_DIR ...]      (each the --out of a `couplet run`)

Prints two markdown tables, one row per run: (1) the mean error per constraint method and gap (the
distance from the continuum's boundary y0 to the constraint layer), with the density and mass
checks; (2) the cost per domain (wall, startup, CPU seconds, steps) and the coupling's share:
the particle program's push + fetch time over its loop (`coupling_share`), the constraint's own
per-step work over the loop, and the continuum's time waiting in the coupling over its wall time.
"""
from __future__ import annotations

import json
import sys
from pathlib import Path


def load(run: Path) -> dict:
    s = json.loads((Path(run) / "summary.json").read_text())
    doms = s["config"]["domains"]
    particle = next(n for n, d in doms.items() if d["solver"] in ("dpd", "md"))
    continuum = next(n for n, d in doms.items() if d["solver"] == "fdm")
    P, C = doms[particle]["params"], doms[continuum]["params"]["channel"]
    wall = P.get("wall_thickness", 0.0) if P["coupling"]["bottom"] == "wall" else 0.0
    region = P["box"][1] - wall * (P["coupling"]["top"] == "wall") - wall
    gap = region - P["coupling"]["layer"] - C["y0"]
    m = s["metrics"]
    pm, cm = s["domains"][particle], s["domains"][continuum]
    loop = pm["metrics"]["loop_s"]
    return {"run": str(run), "method": P["coupling"]["constraint"], "ranks": doms[particle]["ranks"], "gap": gap,
            "H": C["y0"] + C["L"], "box": P["box"], "err": m.get("max_mean_error"),
            "e002": m.get("mean_error_t0.02"), "e01": m.get("mean_error_t0.1"), "es": m.get("mean_error_steady"),
            "flux": m.get("flux_error"), "dens": m.get("density_flatness"), "mass": m.get("mass_mismatch"),
            "p_name": particle, "p_wall": pm["wall_s"], "p_start": pm["startup_s"], "p_cpu": pm["cpu_s"],
            "p_steps": pm["steps"], "n": pm["metrics"]["n_particles"], "loop": loop,
            "share": pm["metrics"]["coupling_share"], "constraint": pm["metrics"]["constraint_s"] / loop,
            "c_wall": cm["wall_s"], "c_cpu": cm["cpu_s"], "c_steps": cm["steps"], "c_wait": cm["coupling_s"] / cm["wall_s"]}


def tables(rows: list[dict]) -> str:
    f = (lambda x: "" if x is None else f"{x:.3f}")
    out = ["| particles (box) | method | ranks | gap | max_mean_error | t nu/H^2 = 0.02 / 0.1 / steady | flux_error | density_flatness"
           " | mass_mismatch |", "|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        box = "x".join(f"{b:g}" for b in r["box"])
        out.append(f"| {r['p_name']} ({box}) | {r['method']} | {r['ranks']} | {r['gap']:g} | {f(r['err'])} | {f(r['e002'])} / {f(r['e01'])}"
                   f" / {f(r['es'])} | {f(r['flux'])} | {f(r['dens'])} | {r['mass']:g} |")
    out += ["", "| method | gap | particle steps x N | particle wall / startup / CPU s | loop s | coupling share"
            " | constraint share | FDM steps | FDM wall / CPU s | FDM waiting share |", "|---|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        out.append(f"| {r['method']} | {r['gap']:g} | {r['p_steps']} x {r['n']:g} | {r['p_wall']:.0f} / {r['p_start']:.0f}"
                   f" / {r['p_cpu']:.0f} | {r['loop']:.0f} | {r['share']:.4f} | {r['constraint']:.3f} | {r['c_steps']}"
                   f" | {r['c_wall']:.0f} / {r['c_cpu']:.0f} | {r['c_wait']:.2f} |")
    return "\n".join(out) + "\n"


def main(argv=None) -> str:
    runs = [Path(a) for a in (sys.argv[1:] if argv is None else argv)]
    if not runs:
        raise SystemExit(__doc__)
    text = tables([load(r) for r in runs])
    print(text)
    return text


if __name__ == "__main__":
    main()
