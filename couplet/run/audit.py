"""The launcher's side of the conservation audits: pair both domains of each interface.

Each domain's RUN/DOMAIN/audit.json holds, per interface and quantity, the amount that left it in
each coupling interval (couplet.solvers.common.audit). What leaves one side must enter the other,
so per interval the imbalance is the sum of the two sides' amounts. summary.json gets

    "audits": {INTERFACE: {QUANTITY: {"intervals": n, "max_imbalance": max_k |a_k + b_k|,
               "total_imbalance": sum_k (a_k + b_k), "max_flux": max_k max(|a_k|, |b_k|),
               "relative": max_imbalance / max_flux, "by": [A, B]}}}

and the metric `audit_<INTERFACE>_<QUANTITY>` = max_imbalance, which a case's [metrics] can bound
(a case whose coupling conserves exactly asserts max = 0 or a round-off bound). An interface whose
sides audited different intervals, or only one side, is reported as such, never silently paired.
"""
from __future__ import annotations

import numpy as np

from couplet.solvers.common.audit import AUDIT
from couplet.solvers.common.rundir import RunDir


def interface_audits(case, run: RunDir) -> tuple[dict, dict, list[str]]:
    """(audits for summary.json, metrics, problems) of a finished run."""
    books = {name: run.read_json(run.domain(name) / AUDIT) or {} for name in case.domains}
    audits, metrics, problems = {}, {}, []
    for iname, iface in case.interfaces.items():
        a, b = iface.domains
        for quantity in sorted(set(books[a].get(iname, {})) | set(books[b].get(iname, {}))):
            sides = [books[d].get(iname, {}).get(quantity) for d in (a, b)]
            where = f"audit of {quantity!r} across interface {iname!r}"
            if None in sides:
                missing = [d for d, s in zip((a, b), sides) if s is None]
                problems.append(f"{where}: only one side measured it (not {missing[0]!r})")
                continue
            ta, tb = (np.asarray(s["t"], float) for s in sides)
            if ta.shape != tb.shape or not np.allclose(ta, tb, rtol=1e-9, atol=1e-12 * max(1.0, ta.max(initial=0))):
                problems.append(f"{where}: the sides audited different intervals ({ta.size} by {a!r},"
                                f" {tb.size} by {b!r})")
                continue
            oa, ob = (np.asarray(s["out"], float) for s in sides)
            imbalance = oa + ob
            flux = float(np.max(np.maximum(np.abs(oa), np.abs(ob)), initial=0.0))
            worst = float(np.max(np.abs(imbalance), initial=0.0))
            audits.setdefault(iname, {})[quantity] = {
                "intervals": int(ta.size), "max_imbalance": worst, "total_imbalance": float(imbalance.sum()),
                "max_flux": flux, "relative": worst / flux if flux > 0 else 0.0, "by": [a, b]}
            metrics[f"audit_{iname}_{quantity}"] = worst
    return audits, metrics, problems
