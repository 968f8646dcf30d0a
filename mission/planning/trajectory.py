"""The piecewise polynomial trajectory that every planning stage hands on (Tang et al. 2022, eqs. 7-8).

Segment i is p_i(tau) = sum_k coeffs[i, k] * tau**k for local time tau in [0, durations_s[i]] (eq. 7, 7th order
by default), and the segments are chained in time (eq. 8). The frame is whatever frame the waypoints were given
in: the planner works in local ENU metres, so positions are ENU m, velocities m/s, and so on.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from math import factorial
from typing import Any

import numpy as np
from numpy.typing import NDArray

MAX_DERIVATIVE = 4  # position .. snap, the orders the minimum-snap objective (eq. 9-10) talks about


@dataclass(frozen=True, eq=False)  # eq=False: == on ndarray fields would be ambiguous; compare arrays explicitly
class PiecewisePolynomial:
    """N polynomial segments in the power basis of LOCAL segment time.

    coeffs: (N, D+1, 3) ascending powers of tau, tau in [0, durations_s[i]] (D = 7 for minimum snap).
    durations_s: (N,) segment durations, all > 0.
    """

    coeffs: NDArray[np.float64]
    durations_s: NDArray[np.float64]

    def __post_init__(self) -> None:
        coeffs = np.asarray(self.coeffs, dtype=float)
        durations_s = np.asarray(self.durations_s, dtype=float).reshape(-1)
        if coeffs.ndim != 3 or coeffs.shape[2] != 3 or coeffs.shape[0] < 1 or coeffs.shape[1] < 1:
            raise ValueError(f"coeffs must have shape (N, order+1, 3) with N >= 1, got {coeffs.shape}")
        if durations_s.shape != (coeffs.shape[0],):
            raise ValueError(
                f"durations_s must have shape ({coeffs.shape[0]},) to match coeffs, got {durations_s.shape}"
            )
        if not np.all(np.isfinite(durations_s)) or np.any(durations_s <= 0):
            raise ValueError("durations_s must be finite and > 0")
        if not np.all(np.isfinite(coeffs)):
            raise ValueError("coeffs must be finite (found NaN or inf)")
        object.__setattr__(self, "coeffs", coeffs)
        object.__setattr__(self, "durations_s", durations_s)

    @property
    def num_segments(self) -> int:
        return int(self.coeffs.shape[0])

    @property
    def order(self) -> int:
        """Polynomial degree of each segment (7 for minimum snap)."""
        return int(self.coeffs.shape[1] - 1)

    @property
    def duration_s(self) -> float:
        return float(self.durations_s.sum())

    @property
    def segment_times_s(self) -> NDArray[np.float64]:
        """(N+1,) cumulative segment boundaries, starting at 0."""
        return np.concatenate(([0.0], np.cumsum(self.durations_s)))

    @property
    def waypoints_m(self) -> NDArray[np.float64]:
        """(N+1, 3) positions at the segment boundaries (the start of each segment, then the end of the last)."""
        starts = self.coeffs[:, 0, :]
        end = self.evaluate(self.duration_s)
        return np.vstack((starts, end))

    def segment(self, i: int) -> PiecewisePolynomial:
        """Segment i alone, as a one-segment trajectory starting at t = 0."""
        if not -self.num_segments <= i < self.num_segments:
            raise IndexError(f"segment index {i} out of range for {self.num_segments} segments")
        return PiecewisePolynomial(self.coeffs[i : i + 1].copy(), self.durations_s[i : i + 1].copy())

    def evaluate(self, t_s: float | NDArray[np.float64], derivative: int = 0) -> NDArray[np.float64]:
        """(len(t), 3) value of the given derivative (0 position .. 4 snap) at global times t_s.

        t_s is clamped to [0, duration_s]; a time exactly on a joint belongs to the later segment (both agree for
        a continuous trajectory). Vectorised: segment lookup by np.searchsorted, Horner's rule over the powers.
        """
        if not isinstance(derivative, (int, np.integer)) or not 0 <= derivative <= MAX_DERIVATIVE:
            raise ValueError(f"derivative must be an integer in 0..{MAX_DERIVATIVE}, got {derivative!r}")
        t = np.atleast_1d(np.asarray(t_s, dtype=float)).reshape(-1)
        if np.any(np.isnan(t)):
            raise ValueError("t_s contains NaN")
        bounds = self.segment_times_s
        t = np.clip(t, 0.0, bounds[-1])
        idx = np.clip(np.searchsorted(bounds, t, side="right") - 1, 0, self.num_segments - 1)
        tau = np.minimum(t - bounds[idx], self.durations_s[idx])[:, None]
        d = int(derivative)
        n = self.order
        if d > n:
            return np.zeros((t.size, 3))
        # Coefficient of tau**(k-d) in the d-th derivative is coeffs[k] * k! / (k-d)!.
        powers = np.arange(d, n + 1)
        falling = np.array([factorial(k) // factorial(k - d) for k in powers], dtype=float)
        dcoeffs = self.coeffs[:, d:, :] * falling[None, :, None]  # (N, n-d+1, 3)
        sel = dcoeffs[idx]  # (M, n-d+1, 3)
        out: NDArray[np.float64] = sel[:, -1, :].copy()
        for k in range(sel.shape[1] - 2, -1, -1):
            out = out * tau + sel[:, k, :]
        return out

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready dict (plain lists); from_dict(to_dict()) round-trips exactly."""
        return {
            "type": "PiecewisePolynomial",
            "basis": "power, local segment time, ascending",
            "coeffs": self.coeffs.tolist(),
            "durations_s": self.durations_s.tolist(),
        }

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> PiecewisePolynomial:
        try:
            coeffs = np.asarray(data["coeffs"], dtype=float)
            durations_s = np.asarray(data["durations_s"], dtype=float)
        except KeyError as exc:
            raise ValueError(f"trajectory dict is missing the field {exc.args[0]!r}") from None
        return cls(coeffs=coeffs, durations_s=durations_s)
