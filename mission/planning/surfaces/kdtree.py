"""How many threads a k-d tree query takes: scipy starts its threads on every call, which costs about 10 ms; a
query of fewer points than ``THREADED_QUERY_POINTS`` runs in the caller's thread."""

from __future__ import annotations

THREADED_QUERY_POINTS = 50_000


def query_workers(points: int) -> int:
    """``workers`` for ``cKDTree.query`` of ``points`` points: all cores for a large query, else one."""
    return -1 if points >= THREADED_QUERY_POINTS else 1
