"""Matching measured corners to model corners, and the pose correction from the matches.

Association is the Hungarian method on Euclidean cost with a gate. Consensus is a
RANSAC over matched pairs: two pairs fix a rigid motion, the largest agreeing set
wins. Two solvers give the correction ``delta`` (robot frame; the new estimate is
``estimate o delta``): the original's small-angle linear system ``W r = b`` and the
closed-form rigid alignment (Kabsch / Umeyama in 2-D).
"""

from __future__ import annotations

import itertools
import math

import numpy as np
from scipy.optimize import linear_sum_assignment

from shared.geometry import Pose2D


def associate(measured: np.ndarray, model: np.ndarray, gate_m: float
              ) -> tuple[np.ndarray, np.ndarray]:
    """Index arrays (measured, model) of the optimal pairs closer than ``gate_m``."""
    if len(measured) == 0 or len(model) == 0:
        return np.zeros(0, int), np.zeros(0, int)
    cost = np.linalg.norm(measured[:, None, :] - model[None, :, :], axis=2)
    rows, cols = linear_sum_assignment(cost)
    keep = cost[rows, cols] < gate_m
    return rows[keep], cols[keep]


def solve_linear(m: np.ndarray, n: np.ndarray, normal_equations: bool = False
                 ) -> Pose2D | None:
    """Small-angle correction from ``W r = b`` (rows ``[1, 0, -m_y]``, ``[0, 1, m_x]``).

    ``lstsq`` (SVD) by default; ``normal_equations`` solves ``(W^T W) r = W^T b`` as the
    original code did. None when the system is degenerate.
    """
    if len(m) < 2:
        return None
    w = np.zeros((2 * len(m), 3))
    w[0::2, 0], w[0::2, 2] = 1.0, -m[:, 1]
    w[1::2, 1], w[1::2, 2] = 1.0, m[:, 0]
    b = (n - m).reshape(-1)
    if normal_equations:
        try:
            r = np.linalg.solve(w.T @ w, w.T @ b)
        except np.linalg.LinAlgError:
            return None
    else:
        r, _, rank, _ = np.linalg.lstsq(w, b, rcond=None)
        if rank < 3:
            return None
    return Pose2D(float(r[0]), float(r[1]), float(r[2])) if np.all(np.isfinite(r)) else None


def solve_rigid(m: np.ndarray, n: np.ndarray) -> Pose2D | None:
    """The rigid motion taking ``m`` onto ``n`` in least squares (exact for exact data)."""
    if len(m) < 2:
        return None
    cm, cn = m.mean(axis=0), n.mean(axis=0)
    h = (m - cm).T @ (n - cn)
    angle = math.atan2(h[0, 1] - h[1, 0], h[0, 0] + h[1, 1])
    c, s = math.cos(angle), math.sin(angle)
    t = cn - np.array([[c, -s], [s, c]]) @ cm
    return Pose2D(float(t[0]), float(t[1]), angle)


def residuals(delta: Pose2D, m: np.ndarray, n: np.ndarray) -> np.ndarray:
    """Distance of each moved measured corner from its model corner."""
    return np.linalg.norm(delta.transform_points(m) - n, axis=1)


def consensus(m: np.ndarray, n: np.ndarray, tol_m: float) -> np.ndarray:
    """Indices of the largest set of pairs one rigid motion fits within ``tol_m``.

    Every two pairs propose a motion; ties go to the smaller total residual. Fewer than
    three pairs cannot be checked and are kept as they are.
    """
    if len(m) < 3:
        return np.arange(len(m))
    best, best_key = np.arange(len(m)), (-1, math.inf)
    for i, j in itertools.combinations(range(len(m)), 2):
        if np.linalg.norm(m[i] - m[j]) < 1e-6:
            continue
        delta = solve_rigid(m[[i, j]], n[[i, j]])
        res = residuals(delta, m, n)
        agree = np.flatnonzero(res < tol_m)
        key = (len(agree), float(res[agree].sum()))
        if key[0] > best_key[0] or (key[0] == best_key[0] and key[1] < best_key[1]):
            best, best_key = agree, key
    return best
