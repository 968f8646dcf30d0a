"""Benchmark: our banded closed-form min_snap against two peers, plus the corridor QP. Prints ONE JSON object.

    python bench/minsnap.py            # full run (rotorpy at 200 segments alone takes tens of seconds)
    python bench/minsnap.py --quick    # ours + corridor only, no peers

Sizes are numbers of SEGMENTS N (N+1 waypoints). Waypoints: a 3D random walk (seed 7) with steps of 1-6 m,
so no segment is shorter than rotorpy's 0.1 m merge threshold; durations = segment length / 2 m/s, which is
rotorpy's own time allocation, given to every solver so all three solve the same problem. Times are wall
clock, best of several repeats, of the whole call (input checks and coefficient conversion included).

Peers (pip install rotorpy minsnap-trajectories, the `bench` extra), imported lazily:
- rotorpy MinSnap: dense QP per axis with cvxopt; C4 at joints, vel/acc/jerk 0 at the ends, plus an
  inequality v(T/2) <= v_max per axis (set to 1e6 here so it is inactive) and a 4th QP for yaw (zeros) that
  is included in its time. Run in a child process with a timeout.
- minsnap-trajectories: Bry/Richter closed form with dense matrices; degree 7, num_continuous_orders=4
  (C3), jerk pinned to 0 at both ends so the end conditions match ours.
Each peer's trajectory is compared with ours (positions at segment midpoints, snap cost) under "agreement".
"""

from __future__ import annotations

import json
import multiprocessing as mp
import os
import sys
import time

import numpy as np

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), ".."))

from mission.planning.corridor import segment_box
from mission.planning.minsnap import allocate_durations, corridor_min_snap, min_snap, snap_cost
from mission.planning.trajectory import PiecewisePolynomial

OURS_SIZES = (10, 20, 50, 100, 200, 500, 1000, 2000, 5000, 10000)
ROTORPY_SIZES = (10, 20, 50, 200)
MST_SIZES = (10, 20, 50, 100, 200)
V_AVG_M_S = 2.0
ROTORPY_TIMEOUT_S = 180.0


def random_walk_m(n_seg: int, seed: int = 7) -> np.ndarray:
    rng = np.random.default_rng(seed)
    directions = rng.normal(size=(n_seg, 3))
    directions /= np.linalg.norm(directions, axis=1, keepdims=True)
    steps = directions * rng.uniform(1.0, 6.0, size=(n_seg, 1))
    return np.vstack((np.zeros(3), np.cumsum(steps, axis=0))) + np.array([0.0, 0.0, 20.0])


def problem(n_seg: int) -> tuple[np.ndarray, np.ndarray]:
    w = random_walk_m(OURS_SIZES[-1])[: n_seg + 1]
    return w, np.linalg.norm(np.diff(w, axis=0), axis=1) / V_AVG_M_S


def best_ms(fn, repeats: int) -> float:
    best = np.inf
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t0)
    return best * 1e3


def agreement(ours: PiecewisePolynomial, peer: PiecewisePolynomial) -> dict:
    t_mid = ours.segment_times_s[:-1] + 0.5 * ours.durations_s
    j_ours, j_peer = snap_cost(ours), snap_cost(peer)
    return {
        "max_position_diff_m": float(np.abs(ours.evaluate(t_mid) - peer.evaluate(t_mid)).max()),
        "snap_cost_rel_diff": float((j_peer - j_ours) / j_ours),
    }


# ---- rotorpy (child process, so a slow dense QP can be cut off) ----------------------------------------


def _rotorpy_child(n_seg: int, repeats: int, queue) -> None:
    try:
        import cvxopt
        from rotorpy.trajectories.minsnap import MinSnap

        cvxopt.solvers.options["show_progress"] = False
        w, _ = problem(n_seg)
        holder = {}

        def run():
            holder["t"] = MinSnap(w, v_max=1e6, v_avg=V_AVG_M_S, verbose=False)

        ms = best_ms(run, repeats)
        tr = holder["t"]
        queue.put(("ok", ms, tr.x_poly[:, :, ::-1].transpose(0, 2, 1).copy(), np.asarray(tr.delta_t)))
    except Exception as exc:  # report, do not hang the parent
        queue.put(("error", f"{type(exc).__name__}: {exc}", None, None))


def bench_rotorpy(notes: list[str]) -> tuple[dict, dict]:
    try:
        import rotorpy  # noqa: F401
    except ImportError:
        notes.append("rotorpy not installed: rotorpy_ms is null (pip install rotorpy)")
        return {str(n): None for n in ROTORPY_SIZES}, {}
    times, agree = {}, {}
    ctx = mp.get_context("fork")
    for n in ROTORPY_SIZES:
        queue = ctx.Queue()
        proc = ctx.Process(target=_rotorpy_child, args=(n, 3 if n <= 50 else 1, queue))
        proc.start()
        try:
            status, ms, coeffs, durations = queue.get(timeout=ROTORPY_TIMEOUT_S)
        except Exception:
            status, ms = "timeout", None
        proc.join(timeout=5)
        if proc.is_alive():
            proc.terminate()
            proc.join()
        if status != "ok":
            notes.append(f"rotorpy at {n} segments: {status} {ms if status == 'error' else ''}".strip())
            times[str(n)] = None
            continue
        times[str(n)] = ms
        w, dur = problem(n)
        ours = min_snap(w, dur)
        peer = PiecewisePolynomial(coeffs, durations)
        if peer.num_segments != n or not np.allclose(durations, dur):
            notes.append(f"rotorpy at {n} segments solved a different time allocation; agreement skipped")
            continue
        agree[str(n)] = agreement(ours, peer)
    return times, agree


# ---- minsnap-trajectories --------------------------------------------------------------------------------


def bench_mst(notes: list[str]) -> tuple[dict, dict]:
    try:
        import minsnap_trajectories as mst
    except ImportError:
        notes.append("minsnap-trajectories not installed: minsnap_trajectories_ms is null")
        return {str(n): None for n in MST_SIZES}, {}
    times, agree = {}, {}
    for n in MST_SIZES:
        w, dur = problem(n)
        t_ref = np.concatenate(([0.0], np.cumsum(dur)))
        zero = np.zeros(3)
        refs = [
            mst.Waypoint(time=float(t_ref[i]), position=w[i], jerk=zero if i in (0, n) else None) for i in range(n + 1)
        ]
        holder = {}

        def run():
            holder["t"] = mst.generate_trajectory(
                refs, degree=7, idx_minimized_orders=4, num_continuous_orders=4, algorithm="closed-form"
            )

        times[str(n)] = best_ms(run, 5 if n <= 50 else 2)
        peer = PiecewisePolynomial(holder["t"].coefficients, holder["t"].durations)
        agree[str(n)] = agreement(min_snap(w, dur), peer)
    return times, agree


# ---- corridor QP ---------------------------------------------------------------------------------------


def box_halfspaces(p0, p1, half_width_m, end_margin_m):
    """Oriented box around p0-p1 as 6 halfspaces: the planner's own corridor box."""
    return segment_box(p0, p1, half_width_m, end_margin_m).halfspaces()


def zigzag_m(n_seg: int) -> np.ndarray:
    i = np.arange(n_seg + 1)
    return np.c_[4.0 * i, np.where(i % 2 == 0, 0.0, 3.0), 10.0 + np.sin(i)]


def bench_corridor(notes: list[str]) -> tuple[dict, dict]:
    n = 50
    w = zigzag_m(n)
    dur = allocate_durations(w, 3.0, 2.0)
    hs = [box_halfspaces(w[i], w[i + 1], 0.3, 0.3) for i in range(n)]
    holder = {}

    def run():
        holder["r"] = corridor_min_snap(w, dur, hs)

    ms = best_ms(run, 5)
    traj, rep = holder["r"]
    return {str(n): ms}, {
        "contained": rep.contained,
        "max_violation_m": rep.max_violation_m,
        "max_continuity_error": rep.max_continuity_error,
        "solver_status": rep.solver_status,
        "polish_status": rep.polish_status,
        "iterations": rep.iterations,
        "corridor": "zig-zag 4 m x 3 m in x-y, z = 10 + sin(i); boxes +-0.3 m across, 0.3 m past each end",
    }


def main() -> None:
    quick = "--quick" in sys.argv
    notes: list[str] = []
    load_start = os.getloadavg()
    ours = {}
    for n in OURS_SIZES:
        w, dur = problem(n)
        ours[str(n)] = best_ms(lambda: min_snap(w, dur), 20 if n <= 1000 else 5)
    corridor_ms, corridor_info = bench_corridor(notes)
    if quick:
        rotorpy_ms, rot_agree = {}, {}
        mst_ms, mst_agree = {}, {}
        notes.append("--quick: peers not run")
    else:
        mst_ms, mst_agree = bench_mst(notes)
        rotorpy_ms, rot_agree = bench_rotorpy(notes)

    def ratio(peer: dict) -> float | None:
        return peer["200"] / ours["200"] if peer.get("200") else None

    out = {
        "ours_ms": ours,
        "rotorpy_ms": rotorpy_ms,
        "minsnap_trajectories_ms": mst_ms,
        "corridor_qp_ms": corridor_ms,
        "ratios": {
            "rotorpy_over_ours_200": ratio(rotorpy_ms),
            "minsnap_trajectories_over_ours_200": ratio(mst_ms),
        },
        "agreement": {"rotorpy": rot_agree, "minsnap_trajectories": mst_agree},
        "corridor_qp": corridor_info,
        "machine": {
            "cpus": os.cpu_count(),
            "python": sys.version.split()[0],
            "loadavg_1_5_15_start": [round(x, 2) for x in load_start],
            "loadavg_1_5_15_end": [round(x, 2) for x in os.getloadavg()],
        },
        "notes": notes
        + [
            "sizes are segments (N+1 waypoints); durations = length / 2 m/s for every solver",
            "rotorpy time includes its 4th (yaw) QP and dense Python matrix assembly; its v_max midpoint "
            "inequality is set to 1e6 (inactive)",
            "minsnap-trajectories run with degree 7, C3 continuity, jerk = 0 at the ends (same optimum as ours)",
        ],
    }
    print(json.dumps(out, indent=1))


if __name__ == "__main__":
    main()
