"""`couplet sweep`: run a case for each value of one key; tabulate cost against error."""
from __future__ import annotations

import json
from pathlib import Path

from .case import load_case, parse_override
from .launch import default_out, run_case


def pick_error_metric(metrics: dict) -> str | None:
    """The first metric whose name says it is an error or a difference."""
    for key in metrics:
        if any(w in key for w in ("error", "diff")):
            return key
    return next(iter(metrics), None)


def sweep(case_name, vary: str, out=None, overrides=None, metric: str | None = None, quiet=False) -> dict:
    key, values = vary.split("=", 1) if "=" in vary else (vary, "")
    values = [v for v in values.split(",") if v]
    if not values:
        raise ValueError(f"--vary {vary!r}: expected KEY=v1,v2,...")
    case = load_case(case_name, overrides)
    for v in values:   # validate every point before running any
        load_case(case_name, (overrides or []) + [f"{key}={v}"])
    out = Path(out) if out else default_out(case).with_name(default_out(case).name + "-sweep")
    rows = []
    for v in values:
        summary = run_case(case_name, out / f"{key}={v}", (overrides or []) + [f"{key}={v}"], quiet=quiet)
        rows.append({"value": parse_override(f"x={v}")[1], "status": summary["status"],
                     "wall_s": summary["wall_s"], "metrics": summary["metrics"],
                     "steps": {d: e.get("steps") for d, e in summary["domains"].items()}})
    metric = metric or pick_error_metric(rows[0]["metrics"] if rows else {})
    result = {"case": case.name, "key": key, "metric": metric, "rows": rows}
    out.mkdir(parents=True, exist_ok=True)
    (out / "sweep.json").write_text(json.dumps(result, indent=1))
    _plot(result, out / "sweep.png")
    result["out"] = str(out)
    return result


def table(result: dict) -> str:
    metric = result["metric"]
    lines = [f"{result['key']:>16} {'status':>8} {'wall_s':>9} {metric or '':>24}"]
    for row in result["rows"]:
        value = row["metrics"].get(metric)
        lines.append(f"{row['value']!s:>16} {row['status']:>8} {row['wall_s']:9.2f} "
                     f"{'' if value is None else f'{value:24.4e}'}")
    return "\n".join(lines)


def _plot(result: dict, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    metric = result["metric"]
    pts = [(r["metrics"][metric], r["wall_s"], r["value"]) for r in result["rows"]
           if metric and isinstance(r["metrics"].get(metric), (int, float))]
    fig, ax = plt.subplots(figsize=(5, 4))
    if pts:
        err, wall, labels = zip(*pts)
        ax.plot(err, wall, "o-")
        for e, w, lab in pts:
            ax.annotate(f"{result['key'].split('.')[-1]}={lab}", (e, w), fontsize=7)
        if min(err) > 0:
            ax.set_xscale("log")
    ax.set_xlabel(metric or "error")
    ax.set_ylabel("wall time [s]")
    ax.set_title(f"{result['case']}: cost against error")
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
