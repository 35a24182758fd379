"""First-contact times between robot candidates (constant velocities or piecewise-linear paths)
and piecewise-linear pedestrian samples, checked continuously in time.

A forecast gives each pedestrian sample at the knots ``t_j = j * dt`` (j = 0 is now, the observed
position); in between, the pedestrian is taken to move linearly (as the simulator moves the
replayed pedestrians between annotation frames), and the robot candidate ``v`` is at ``v t`` (or
moves linearly between its own knots).
Within one knot interval the relative position is then linear in time, so the earliest time at
which the centre distance falls to ``reach`` (robot radius + pedestrian radius + margin) [m] is
the smaller root of a quadratic: the check is exact, the limit of infinitely fine sub-steps, and
a pedestrian crossing the robot's path between two 0.4 s forecast steps is never missed.

Two implementations with the same result: :func:`first_contact` (numba, the planners' path) and
:func:`first_contact_numpy` (vectorised numpy, the reference in the tests and the benchmark).
The numba kernel first bounds each pedestrian's samples over each knot interval by a box and
skips the intervals whose box, grown by ``reach``, the robot's box over that interval does not
meet: a pedestrian sample inside one box and the robot inside the other cannot come within
``reach``, so the times are those of the exact check, bit for bit (tested), for a fraction of
the work when most pedestrians are far.
"""

from __future__ import annotations

import math

import numba
import numpy as np

NO_CONTACT = np.inf


#: [m] slack added to ``reach`` before a bounding-box test may skip an interval: far above the
#: rounding of the exact test on positions of tens of metres, so skipping never changes a result
PRUNE_SLACK = 1e-6


@numba.njit(cache=True)
def _sample_boxes(knots: np.ndarray, valid: np.ndarray) -> np.ndarray:
    """(K, T+1, 4) [m] bounding box (x min, x max, y min, y max) of the samples that knot j and,
    when valid, knot j+1 hold: every sample stays inside it over interval j (linear motion)."""
    n_ped, n_knots, n_samp = knots.shape[0], knots.shape[1], knots.shape[2]
    box = np.empty((n_ped, n_knots, 4))
    for k in range(n_ped):
        for j in range(n_knots):
            lo_x, hi_x, lo_y, hi_y = np.inf, -np.inf, np.inf, -np.inf
            last = j + 1 if j + 1 < n_knots and valid[k, j + 1] else j
            for jj in range(j, last + 1):
                for s in range(n_samp):
                    x, y = knots[k, jj, s, 0], knots[k, jj, s, 1]
                    lo_x, hi_x = min(lo_x, x), max(hi_x, x)
                    lo_y, hi_y = min(lo_y, y), max(hi_y, y)
            box[k, j, 0], box[k, j, 1], box[k, j, 2], box[k, j, 3] = lo_x, hi_x, lo_y, hi_y
    return box


@numba.njit(cache=True, fastmath=False)
def _first_contact_kernel(
    robot: np.ndarray,  # (C, T+1, 2) [m] candidate robot positions at the knots
    knots: np.ndarray,  # (K, T+1, S, 2) [m]
    valid: np.ndarray,  # (K, T+1) bool
    dt: float,  # [s]
    reach: float,  # [m]
    out: np.ndarray,  # (C, K, S) [s]
) -> None:
    n_cand, n_ped, n_knots, n_samp = robot.shape[0], knots.shape[0], knots.shape[1], knots.shape[2]
    r2 = reach * reach
    box = _sample_boxes(knots, valid)
    near = np.empty(n_knots, dtype=np.bool_)
    pad = reach + PRUNE_SLACK
    for c in range(n_cand):
        for k in range(n_ped):
            # knot j and interval j can hold a contact only where the robot's box over the interval,
            # grown by reach, meets the samples' box: skipping the rest changes no result
            any_near = False
            for j in range(n_knots):
                last = j + 1 if j + 1 < n_knots and valid[k, j + 1] else j
                rx0, rx1 = robot[c, j, 0], robot[c, last, 0]
                ry0, ry1 = robot[c, j, 1], robot[c, last, 1]
                near[j] = valid[k, j] and (
                    min(rx0, rx1) - pad <= box[k, j, 1] and max(rx0, rx1) + pad >= box[k, j, 0]
                    and min(ry0, ry1) - pad <= box[k, j, 3] and max(ry0, ry1) + pad >= box[k, j, 2])
                any_near = any_near or near[j]
            if not any_near:
                for s in range(n_samp):
                    out[c, k, s] = np.inf
                continue
            for s in range(n_samp):
                hit = np.inf
                for j in range(n_knots):
                    if not near[j]:
                        continue
                    t0 = j * dt
                    dx0 = knots[k, j, s, 0] - robot[c, j, 0]
                    dy0 = knots[k, j, s, 1] - robot[c, j, 1]
                    c0 = dx0 * dx0 + dy0 * dy0 - r2
                    if c0 <= 0.0:  # in contact at the knot itself
                        hit = t0
                        break
                    if j + 1 >= n_knots or not valid[k, j + 1]:
                        continue
                    ex = knots[k, j + 1, s, 0] - robot[c, j + 1, 0] - dx0
                    ey = knots[k, j + 1, s, 1] - robot[c, j + 1, 1] - dy0
                    a = ex * ex + ey * ey
                    b = dx0 * ex + dy0 * ey
                    if a <= 0.0 or b >= 0.0:  # not approaching within this interval
                        continue
                    disc = b * b - a * c0
                    if disc < 0.0:
                        continue
                    u = (-b - math.sqrt(disc)) / a
                    if u <= 1.0:
                        hit = t0 + u * dt
                        break
                out[c, k, s] = hit


def constant_velocity_path(velocities: np.ndarray, n_knots: int, dt: float) -> np.ndarray:
    """Robot positions (C, n_knots, 2) [m] at ``j * dt`` for constant velocities (C, 2) [m/s]."""
    v = np.asarray(velocities, dtype=np.float64)
    return v[:, None, :] * (np.arange(n_knots) * dt)[None, :, None]


def _inputs(robot: np.ndarray, knots: np.ndarray, valid: np.ndarray | None, dt: float) -> tuple:
    p = np.ascontiguousarray(knots, dtype=np.float64)
    if p.ndim != 4 or p.shape[-1] != 2:
        raise ValueError(f"knots must have shape (K, T+1, S, 2), got {p.shape}")
    r = np.asarray(robot, dtype=np.float64)
    if r.ndim == 2 and r.shape[1] == 2:  # constant velocities
        r = constant_velocity_path(r, p.shape[1], dt)
    if r.ndim != 3 or r.shape[1:] != (p.shape[1], 2):
        raise ValueError(f"robot must be velocities (C, 2) or positions (C, {p.shape[1]}, 2), got {r.shape}")
    m = np.ones(p.shape[:2], dtype=np.bool_) if valid is None else np.ascontiguousarray(valid, dtype=np.bool_)
    if m.shape != p.shape[:2]:
        raise ValueError(f"valid must have shape {p.shape[:2]}, got {m.shape}")
    return np.ascontiguousarray(r), p, m


def first_contact(
    robot: np.ndarray, knots: np.ndarray, valid: np.ndarray | None, dt: float, reach: float
) -> np.ndarray:
    """Earliest contact time [s] (inf: none within the knots) of every (candidate, pedestrian,
    sample). ``robot``: constant velocities (C, 2) [m/s] from the origin at t = 0, or
    piecewise-linear paths given by their positions at the knots (C, T+1, 2) [m]; knots
    (K, T+1, S, 2) [m] at ``j * dt`` [s]; valid (K, T+1) (an interval is checked when both its
    knots are valid, a lone valid knot at its own time). Returns (C, K, S) float64."""
    r, p, m = _inputs(robot, knots, valid, dt)
    out = np.empty((r.shape[0], p.shape[0], p.shape[2]))
    _first_contact_kernel(r, p, m, float(dt), float(reach), out)
    return out


def first_contact_numpy(
    robot: np.ndarray, knots: np.ndarray, valid: np.ndarray | None, dt: float, reach: float
) -> np.ndarray:
    """Vectorised numpy version of :func:`first_contact` (same contract and result)."""
    r, p, m = _inputs(robot, knots, valid, dt)
    n_knots = p.shape[1]
    t = np.arange(n_knots) * dt  # (J,)
    d = p[None] - r[:, None, :, None, :]  # (C, K, J, S, 2)
    c0 = np.einsum("...i,...i->...", d, d) - reach * reach  # (C, K, J, S)
    e = d[:, :, 1:] - d[:, :, :-1]
    a = np.einsum("...i,...i->...", e, e)
    b = np.einsum("...i,...i->...", d[:, :, :-1], e)
    disc = b * b - a * c0[:, :, :-1]
    with np.errstate(invalid="ignore", divide="ignore"):
        u = (-b - np.sqrt(np.maximum(disc, 0.0))) / a
    seg_ok = (m[:, :-1] & m[:, 1:])[None, :, :, None]
    seg_hit = seg_ok & (c0[:, :, :-1] > 0) & (a > 0) & (b < 0) & (disc >= 0) & (u <= 1.0)
    seg_time = np.where(seg_hit, t[:-1][None, None, :, None] + u * dt, np.inf)
    knot_time = np.where(m[None, :, :, None] & (c0 <= 0), t[None, None, :, None], np.inf)
    first = np.minimum(knot_time.min(axis=2), seg_time.min(axis=2) if n_knots > 1 else np.inf)
    return first
