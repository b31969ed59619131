"""Received frames, stored per field, per time stamp and per peer.

A Frame is what one peer rank committed for one field at one time stamp (and coupling
iteration: commit(t, iteration=k); 0 for a plain commit). The FrameLog answers: which stamps
hold data of a field and iteration in [lo, hi], and the frames (from all peers) at a stamp, in
peer order.
Points that did not move since a peer's previous frame are shared (the same
array object), which lets the Uniface reuse its cached sampling operator.
"""
from __future__ import annotations

import bisect
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Frame:
    field: str
    stamp: float
    peer: int
    points: np.ndarray  # [n, dim]
    values: np.ndarray  # [n, k]
    iteration: int = 0


class FrameLog:
    """Frames of one interface, indexed by (field, iteration) -> sorted stamps -> {peer: Frame}."""

    def __init__(self, memory: int | None = None):
        self.memory = memory
        self._stamps: dict[tuple[str, int], list[float]] = {}
        self._frames: dict[tuple[str, int], dict[float, dict[int, Frame]]] = {}
        self._names: set[str] = set()
        self.version = 0            # changes whenever a frame is added or dropped

    def add(self, frame: Frame) -> None:
        key = (frame.field, frame.iteration)
        self.version += 1
        self._names.add(frame.field)
        stamps = self._stamps.setdefault(key, [])
        by_stamp = self._frames.setdefault(key, {})
        if frame.stamp not in by_stamp:
            bisect.insort(stamps, frame.stamp)
            by_stamp[frame.stamp] = {}
        by_stamp[frame.stamp][frame.peer] = frame
        if self.memory is not None:
            while len(stamps) > self.memory:
                del by_stamp[stamps.pop(0)]

    @property
    def fields(self) -> list[str]:
        return sorted(self._names)

    def has(self, field: str) -> bool:
        return field in self._names

    def stamps(self, field: str, lo: float = -np.inf, hi: float = np.inf, iteration: int = 0) -> np.ndarray:
        """Sorted stamps in [lo, hi] holding data of `field` at `iteration`."""
        stamps = self._stamps.get((field, iteration), [])
        i, j = bisect.bisect_left(stamps, lo), bisect.bisect_right(stamps, hi)
        return np.array(stamps[i:j], dtype=float)

    def at(self, field: str, stamp: float, iteration: int = 0) -> list[Frame]:
        """Frames of `field` at `stamp` and `iteration`, in peer order."""
        frames = self._frames[(field, iteration)][stamp]
        return [frames[p] for p in sorted(frames)]

    def frames(self) -> list[Frame]:
        """Every frame held, by field and iteration, stamp and peer."""
        return [f for key in sorted(self._frames) for s in self._stamps[key] for _, f in
                sorted(self._frames[key][s].items())]

    def forget(self, t: float, keep_latest: bool = False) -> None:
        """Drop frames stamped <= t (optionally keeping each field's latest stamp)."""
        self.version += 1
        for field, stamps in self._stamps.items():
            n = bisect.bisect_right(stamps, t)
            if keep_latest and n == len(stamps):
                n -= 1
            for s in stamps[:n]:
                del self._frames[field][s]
            del stamps[:n]

    def set_memory(self, n: int | None) -> None:
        self.memory = n
        self.version += 1
        if n is not None:
            for field, stamps in self._stamps.items():
                while len(stamps) > n:
                    del self._frames[field][stamps.pop(0)]

    def next_after(self, t: float, iteration: int) -> tuple[float, int] | None:
        """The earliest (stamp, iteration) held after (t, iteration) in that order, over all fields."""
        best = None
        for (_, it), stamps in self._stamps.items():
            for s in stamps[bisect.bisect_left(stamps, t):]:
                if (s, it) > (t, iteration):
                    best = (s, it) if best is None else min(best, (s, it))
                    break
        return best
