"""One FEM side of an implicit exchange over one Uniface: commits stamped (t, iteration), fetches by
iteration (Uniface.commit(t, iteration=k), fetch(..., iteration=k)), with the case's spatial sampler
of a field, Exact where the case names none. The stopping rule, the accelerators and the window
checkpoint are the interface library's (couplet.interface.algorithms)."""
from __future__ import annotations

import numpy as np

from couplet.interface import spatial as spatial_mod
from couplet.interface import temporal as temporal_mod


class Exchange:
    """push / commit(t, k) / fetch(name, points, t, k) over `uniface` with the case's `fields`."""

    EXACT_SPACE = spatial_mod.Exact(1e-8)
    EXACT_TIME = temporal_mod.Exact(1e-6)

    def __init__(self, uniface, fields: dict | None = None):
        self.uniface, self.fields = uniface, dict(fields or {})

    def push(self, name: str, points, values) -> None:
        self.uniface.push(name, points, values)

    def push_scalar(self, name: str, value: float) -> None:
        self.uniface.push(name, np.zeros((1, self.uniface.dim)), np.array([float(value)]))

    def commit(self, t: float, iteration: int) -> None:
        self.uniface.commit(t, iteration=iteration)

    def fetch(self, name: str, points, t: float, iteration: int) -> np.ndarray:
        """Values of `name` at `points` in the peer's commit (t, iteration)."""
        cfg = self.fields.get(name)
        sp = cfg.spatial if cfg is not None else self.EXACT_SPACE
        return self.uniface.fetch(name, points, t, sp, self.EXACT_TIME, iteration=iteration)

    def scalar(self, name: str, t: float, iteration: int) -> float:
        return float(self.uniface.fetch_values(name, t, self.EXACT_TIME, iteration=iteration)[0])
