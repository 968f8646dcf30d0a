"""The level-luffing portal crane's two four-bar linkages in the boom's vertical plane (x out, z up, metres), derived
from the main dimensions and solved for a boom angle. The jib system: the boom (crank) turns about its root hinge H;
the nose beam (coupler) is pinned at the boom tip T, its front arm reaching the nose N, its rear arm the rear end R;
the large pull rod (rocker) runs from the A-frame apex pin A to R. Level luffing asks N to stay at one height while
the boom turns: for each boom angle that fixes where N is (on the level line, a front arm's length from T), so where
R must be; the rear arm (its length and its angle to the front arm) and the pull rod's length are the least-squares
fit of |R - A| = rod over the luff range (the reference pose weighted most), refined on the solved linkage's nose
heights. The balance system: the balance beam turns about its pivot O on the apex, its front arm pinned to the small
pull rod, whose other end is on the boom; the front arm's length, the rod's length and how fast the beam turns with
the boom are the least-squares fit of the linkage closing at the range's two ends and at the reference pose with the
beam at its reference angle there (a fit, not exact: solved, the beam lies within a few degrees of it).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

Vec2 = NDArray[np.float64]


def _unit(rad: float) -> Vec2:
    return np.array([math.cos(rad), math.sin(rad)])


def _turn(v: Vec2, rad: float) -> Vec2:
    c, s = math.cos(rad), math.sin(rad)
    return np.array([c * v[0] - s * v[1], s * v[0] + c * v[1]])


def least_squares(
    residual: Callable[[NDArray[np.float64]], NDArray[np.float64]],
    x0: Sequence[float] | NDArray[np.float64],
    iterations: int = 60,
) -> NDArray[np.float64]:
    """Levenberg-Marquardt on a few parameters with a forward-difference Jacobian: the minimiser of the residual's
    sum of squares near ``x0``. (Three parameters, a few dozen residuals: scipy.optimize would do the same, but
    takes a second to import on every config load.)"""
    x = np.asarray(x0, dtype=float)
    r = residual(x)
    damping = 1e-3
    for _ in range(iterations):
        step = 1e-7 * np.maximum(np.abs(x), 1.0)
        jac = np.column_stack([(residual(x + step[i] * np.eye(len(x))[i]) - r) / step[i] for i in range(len(x))])
        jtj, g = jac.T @ jac, jac.T @ r
        while True:
            dx = np.linalg.solve(jtj + damping * np.diag(np.diag(jtj) + 1e-12), -g)
            trial = residual(x + dx)
            if trial @ trial < r @ r:
                x, r, damping = x + dx, trial, max(damping / 3, 1e-9)
                break
            damping *= 4
            if damping > 1e8:
                return x
        if np.abs(dx).max() < 1e-10 * max(np.abs(x).max(), 1.0):
            break
    return x


def circle_meet(c0: Vec2, r0: float, c1: Vec2, r1: float) -> tuple[Vec2, Vec2] | None:
    """The two points at ``r0`` from ``c0`` and ``r1`` from ``c1`` (left of c0 -> c1 first), None if the circles
    do not meet (the linkage cannot close)."""
    d = float(np.linalg.norm(c1 - c0))
    if d < 1e-9 or d > r0 + r1 or d < abs(r0 - r1):
        return None
    x = (d * d + r0 * r0 - r1 * r1) / (2 * d)
    h = math.sqrt(max(r0 * r0 - x * x, 0.0))
    u = (c1 - c0) / d
    n = np.array([-u[1], u[0]])
    return c0 + x * u + h * n, c0 + x * u - h * n


@dataclass(frozen=True)
class JibLinkage:
    hinge: Vec2  # H
    boom_m: float
    apex_pin: Vec2  # A
    front_arm_m: float
    nose_height_m: float
    rear_arm_m: float  # derived
    rear_bend_rad: float  # derived: the rear arm's direction is the front arm's, reversed, turned by this
    pull_rod_m: float  # derived

    def boom_tip(self, boom_rad: float) -> Vec2:
        return self.hinge + self.boom_m * _unit(boom_rad)

    def level_nose(self, boom_rad: float) -> Vec2 | None:
        """Where the nose must be for a level luff at this boom angle (None if the front arm cannot reach)."""
        tip = self.boom_tip(boom_rad)
        dz = self.nose_height_m - tip[1]
        if abs(dz) >= self.front_arm_m:
            return None
        return np.array([tip[0] + math.sqrt(self.front_arm_m**2 - dz * dz), self.nose_height_m])

    def solve(self, boom_rad: float) -> tuple[Vec2, Vec2, Vec2] | None:
        """(boom tip T, rear end R, nose N) at this boom angle; None where the linkage does not close."""
        tip = self.boom_tip(boom_rad)
        meet = circle_meet(tip, self.rear_arm_m, self.apex_pin, self.pull_rod_m)
        if meet is None:
            return None
        want = _rear_for(self, boom_rad)  # the branch the linkage is built in: nearest the level-luff position
        rear = min(meet, key=lambda p: float(np.linalg.norm(p - want))) if want is not None else meet[0]
        back = (rear - tip) / self.rear_arm_m
        nose = tip - _turn(back, -self.rear_bend_rad) * self.front_arm_m
        return tip, rear, nose


def _rear_for(jib: JibLinkage, boom_rad: float, arm: float | None = None, bend: float | None = None) -> Vec2 | None:
    nose = jib.level_nose(boom_rad)
    if nose is None:
        return None
    tip = jib.boom_tip(boom_rad)
    u = (nose - tip) / jib.front_arm_m
    return tip + _turn(-u, jib.rear_bend_rad if bend is None else bend) * (jib.rear_arm_m if arm is None else arm)


def derive_jib(
    hinge: Vec2,
    boom_m: float,
    apex_pin: Vec2,
    front_arm_m: float,
    nose_height_m: float,
    luff_range_rad: tuple[float, float],
    reference_rad: float,
) -> JibLinkage:
    """The jib linkage whose nose stays nearest ``nose_height_m`` over the luff range; ValueError if the nose cannot
    be on that level somewhere in the range (the front arm too short for the boom tip's height there)."""
    jib = JibLinkage(hinge, boom_m, apex_pin, front_arm_m, nose_height_m, 0.0, 0.0, 0.0)
    angles = np.append(np.linspace(*luff_range_rad, 25), reference_rad)
    for a in angles:
        if jib.level_nose(float(a)) is None:
            raise ValueError(
                f"the nose beam's front arm ({front_arm_m:g} m) cannot hold the nose at {nose_height_m:g} m with the "
                f"boom at {math.degrees(a):.1f} deg"
            )
    weights = np.append(np.ones(25), 10.0)

    def residual(x: NDArray[np.float64]) -> NDArray[np.float64]:
        arm, bend, rod = x
        rears = [_rear_for(jib, float(a), arm, bend) for a in angles]
        return weights * np.array([np.linalg.norm(r - apex_pin) - rod for r in rears if r is not None])

    rear_guess = _rear_for(jib, reference_rad, 0.6 * front_arm_m, -0.7)
    assert rear_guess is not None  # the nose reaches its level at the reference: checked above
    guess_rod = float(np.linalg.norm(rear_guess - apex_pin))
    first = least_squares(residual, [0.6 * front_arm_m, -0.7, guess_rod])

    def nose_error(x: NDArray[np.float64]) -> NDArray[np.float64]:  # the linkage itself: its nose off the level
        trial = JibLinkage(hinge, boom_m, apex_pin, front_arm_m, nose_height_m, abs(x[0]), x[1], abs(x[2]))
        closed = [trial.solve(float(a)) for a in angles]
        return weights * np.array([2 * front_arm_m if c is None else c[2][1] - nose_height_m for c in closed])

    fitted = least_squares(nose_error, first)  # refined on what the nose does, from the rod-length fit
    arm, bend, rod = (float(v) for v in fitted)
    return JibLinkage(hinge, boom_m, apex_pin, front_arm_m, nose_height_m, abs(arm), bend, abs(rod))


@dataclass(frozen=True)
class BalanceLinkage:
    hinge: Vec2  # H
    rod_at_m: float  # the small pull rod's pin on the boom, from the hinge
    pivot: Vec2  # O
    rear_arm_m: float
    front_arm_m: float  # derived
    small_rod_m: float  # derived
    reference_rad: float  # the boom angle at which the beam lies at beam_reference_rad
    beam_reference_rad: float
    gain: float  # derived: d(beam angle) / d(boom angle), near the fit

    def rod_pin(self, boom_rad: float) -> Vec2:
        return self.hinge + self.rod_at_m * _unit(boom_rad)

    def solve(self, boom_rad: float) -> tuple[Vec2, Vec2, Vec2] | None:
        """(boom pin S, beam front end F, beam rear end B); None where the linkage does not close."""
        pin = self.rod_pin(boom_rad)
        meet = circle_meet(self.pivot, self.front_arm_m, pin, self.small_rod_m)
        if meet is None:
            return None
        want = self.pivot + self.front_arm_m * _unit(
            self.beam_reference_rad + self.gain * (boom_rad - self.reference_rad)
        )
        front = min(meet, key=lambda p: float(np.linalg.norm(p - want)))
        rear = self.pivot - (front - self.pivot) / self.front_arm_m * self.rear_arm_m
        return pin, front, rear


def derive_balance(
    hinge: Vec2,
    rod_at_m: float,
    pivot: Vec2,
    rear_arm_m: float,
    beam_reference_rad: float,
    luff_range_rad: tuple[float, float],
    reference_rad: float,
) -> BalanceLinkage:
    """The balance linkage fitted to close at both ends of the luff range and at the reference pose."""
    angles = (luff_range_rad[0], reference_rad, luff_range_rad[1])

    def residual(x: NDArray[np.float64]) -> list[float]:
        front, rod, gain = x
        out = []
        for a in angles:
            end = pivot + front * _unit(beam_reference_rad + gain * (a - reference_rad))
            out.append(float(np.linalg.norm(end - (hinge + rod_at_m * _unit(a)))) - rod)
        return out

    guess = float(np.linalg.norm(pivot - (hinge + rod_at_m * _unit(reference_rad))))
    front, rod, gain = (
        float(v) for v in least_squares(lambda x: np.array(residual(x)), [0.5 * guess, 0.8 * guess, 1.0])
    )
    return BalanceLinkage(
        hinge, rod_at_m, pivot, rear_arm_m, abs(front), abs(rod), reference_rad, beam_reference_rad, gain
    )
