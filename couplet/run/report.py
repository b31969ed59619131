"""`couplet report RUN`: one HTML page of a finished run, RUN/report.html.

From RUN/summary.json: the status and error, each `[metrics]` check with its value, its reference
(max / min / value with rtol, atol) and pass / FAIL (a listed metric nobody reported is missing),
the other metrics, the conservation audits (per interface and quantity), the cost per domain (wall,
start-up, coupling time and the coupling share of the time after start-up), the whole coupled scene
(every domain's 1D profiles from its fields.h5 on one axis per profile, overlaps shaded, references
dashed: RUN/scene_<profile>.png) and, per domain, the PNG figures the domain wrote into RUN/<domain>/,
else its profiles drawn here (RUN/figures/<domain>_<profile>.png), linked by relative path, so the page
works where the run folder is copied.
"""
from __future__ import annotations

import html
from pathlib import Path

from couplet.interface.errors import ConfigError
from couplet.solvers.common.rundir import RunDir

REFERENCE_KEYS = ("max", "min", "reference", "rtol", "atol")   # summary.json's names
STYLE = ("body{font-family:sans-serif;max-width:70em;margin:2em auto}table{border-collapse:collapse}"
         "td,th{border:1px solid #999;padding:.2em .6em;text-align:left}.pass{color:#070}.fail{color:#b00}"
         "img{max-width:32em;margin:.3em}")


def _number(value) -> str:
    return "—" if value is None else (f"{value:.6g}" if isinstance(value, float) else html.escape(str(value)))


def _table(head: list[str], rows: list[list[str]], cls: str) -> str:
    cells = "".join(f"<th>{h}</th>" for h in head)
    body = "".join("<tr>" + "".join(f"<td>{c}</td>" for c in row) + "</tr>" for row in rows)
    return f'<table class="{cls}"><tr>{cells}</tr>{body}</table>'


REFERENCE_SUFFIXES = ("_analytic", "_ref", "_reference", "_exact")


def profiles(run: RunDir, domains) -> dict[str, dict[str, tuple]]:
    """{group: {domain: (axis, coords, {field: values})}} of the 1D profiles in RUN/<domain>/fields.h5."""
    import h5py
    import numpy as np

    found: dict[str, dict[str, tuple]] = {}
    for name in domains:
        path = run.domain(name) / "fields.h5"
        if not path.is_file():
            continue
        with h5py.File(path, "r") as f:
            for group, g in f.items():
                axis = g.attrs.get("axis")
                if not isinstance(g, h5py.Group) or axis not in g:
                    continue
                coords = np.asarray(g[axis])
                fields = {k: np.asarray(v) for k, v in g.items() if k != axis and np.shape(v) == coords.shape}
                found.setdefault(group, {})[name] = (str(axis), coords, fields)
    return found


def scene_figures(run: RunDir, domains) -> list[Path]:
    """Per profile group, every domain's fields on one axis (references dashed, overlaps shaded):
    RUN/scene_<group>.png."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    written = []
    for group, by_domain in profiles(run, domains).items():
        fig, ax = plt.subplots(figsize=(6, 4))
        spans = []
        for name, (axis, x, fields) in by_domain.items():
            spans.append((x.min(), x.max()))
            for field, values in fields.items():
                ref = field.endswith(REFERENCE_SUFFIXES)
                ax.plot(x, values, "--" if ref else "-", lw=1 if ref else 1.5, label=f"{name}: {field}")
        for i, (lo, hi) in enumerate(spans):
            for lo2, hi2 in spans[i + 1:]:
                if min(hi, hi2) > max(lo, lo2):
                    ax.axvspan(max(lo, lo2), min(hi, hi2), color="0.85", zorder=0)
        ax.set_xlabel(axis)
        ax.set_title(f"{group}: every domain (overlaps shaded, references dashed)")
        ax.legend(fontsize=7)
        fig.tight_layout()
        path = run.path / f"scene_{group}.png"
        fig.savefig(path, dpi=100)
        plt.close(fig)
        written.append(path)
    return written


def domain_figures(run: RunDir, domains) -> dict[str, list[Path]]:
    """For a domain that drew no PNG of its own: its 1D profiles, one figure per profile group,
    RUN/figures/<domain>_<group>.png (references dashed)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    written: dict[str, list[Path]] = {}
    for group, by_domain in profiles(run, domains).items():
        for name, (axis, x, fields) in by_domain.items():
            if any(run.domain(name).glob("*.png")):
                continue
            fig, ax = plt.subplots(figsize=(5, 3.5))
            for field, values in fields.items():
                ref = field.endswith(REFERENCE_SUFFIXES)
                ax.plot(x, values, "--" if ref else "-", lw=1 if ref else 1.5, label=field)
            ax.set_xlabel(axis)
            ax.set_title(f"{name}: {group}")
            ax.legend(fontsize=7)
            fig.tight_layout()
            path = run.path / "figures" / f"{name}_{group}.png"
            path.parent.mkdir(exist_ok=True)
            fig.savefig(path, dpi=100)
            plt.close(fig)
            written.setdefault(name, []).append(path)
    return written


def render(run: RunDir, summary: dict, scenes: list[Path] = (), drawn: dict | None = None) -> str:
    """The page as text."""
    esc = html.escape
    parts = [f"<!DOCTYPE html><html><head><meta charset=\"utf-8\"><title>{esc(summary['case'])}</title>"
             f"<style>{STYLE}</style></head><body>",
             f"<h1>{esc(summary['case'])}: {esc(summary['status'])}</h1>",
             f"<p>wall time {summary['wall_s']:.2f} s; run folder {esc(str(run.path))}</p>"]
    if summary.get("error"):
        parts.append(f'<p class="fail">error: {esc(summary["error"])}</p>')
    rows = []
    for key, check in summary.get("checks", {}).items():
        ref = ", ".join(f"{'value' if k == 'reference' else k} = {_number(check[k])}" for k in REFERENCE_KEYS if k in check)
        verdict = ("missing" if check["value"] is None else "n/a (overridden)" if check["pass"] is None
                   else "pass" if check["pass"] else "FAIL")
        cls = "pass" if verdict == "pass" else "fail"
        rows.append([esc(key), _number(check["value"]), ref, f'<span class="{cls}">{verdict}</span>'])
    parts += ["<h2>Checks</h2>", _table(["metric", "value", "reference", "result"], rows, "checks")]
    others = [[esc(k), _number(v)] for k, v in summary.get("metrics", {}).items() if k not in summary.get("checks", {})]
    if others:
        parts += ["<h2>Other metrics</h2>", _table(["metric", "value"], others, "metrics")]
    audits = [[esc(i), esc(q), str(a["intervals"]), _number(a["max_imbalance"]), _number(a["total_imbalance"]),
               _number(a["max_flux"]), _number(a["relative"])]
              for i, by_q in summary.get("audits", {}).items() for q, a in by_q.items()]
    if audits:
        parts += ["<h2>Conservation audits</h2>",
                  _table(["interface", "quantity", "intervals", "max imbalance", "total imbalance", "max flux",
                          "relative"], audits, "audits")]
    rows = []
    for name, dom in summary["domains"].items():
        if "wall_s" not in dom:
            rows.append([esc(name), esc(dom["solver"]), str(dom["ranks"]), "—", "—", "—", "—", "no result"])
            continue
        running = max(dom["wall_s"] - dom["startup_s"], 1e-12)
        share = 100 * min(dom["coupling_s"] / running, 1.0)
        rows.append([esc(name), esc(dom["solver"]), str(dom["ranks"]), str(dom["steps"]), f"{dom['wall_s']:.2f}",
                     f"{dom['startup_s']:.2f}", f"{dom['coupling_s']:.2f}", f"{share:.0f} %"])
    parts += ["<h2>Cost per domain</h2>",
              _table(["domain", "solver", "ranks", "steps", "wall s", "start-up s", "coupling s",
                      "coupling share (after start-up)"], rows, "cost")]
    parts.append("<h2>Figures</h2>")
    if scenes:
        parts.append("<h3>the coupled scene</h3>" + "".join(
            f'<img src="{esc(p.relative_to(run.path).as_posix())}" alt="{esc(p.stem)}">' for p in scenes))
    for name in summary["domains"]:
        pngs = sorted(run.domain(name).glob("*.png")) or (drawn or {}).get(name, [])
        parts.append(f"<h3>{esc(name)}</h3>")
        parts.append("".join(f'<img src="{esc(p.relative_to(run.path).as_posix())}" alt="{esc(p.stem)}">'
                             for p in pngs) or "<p>no figures</p>")
    parts.append("</body></html>\n")
    return "\n".join(parts)


def write_report(run_dir: str | Path) -> Path:
    """Write RUN/report.html from RUN/summary.json; returns its path."""
    run = RunDir(run_dir)
    summary = run.read_json(run.summary_file)
    if summary is None:
        raise ConfigError(f"{run.summary_file}: no summary here; `couplet report` takes the folder of a finished run")
    out = run.path / "report.html"
    domains = summary["domains"]
    RunDir.write_text(out, render(run, summary, scene_figures(run, domains), domain_figures(run, domains)))
    return out
