"""A smooth under-approximation of what the box can do along a row (issue 14, item 3).

Eq. (18)'s box term is sum_i max(a_i u_min_i, a_i u_max_i) = a.m + sum_i r_i |a_i| with
m = (u_min + u_max) / 2 and r = (u_max - u_min) / 2 >= 0. Its |a_i| kinks where a
component of the row changes sign (for the energy barrier a = -B^T qd: where a joint speed
changes sign), and the QP's input jumps there. Replacing |s| by

    sabs(s) = sqrt(s^2 + eps^2) - eps,      |s| - eps <= sabs(s) <= |s|,

gives a C-infinity b_F that never overestimates the box's reach (b_F_smooth <= b_F, so
b_F_smooth > 0 still implies the row meets the box) and is at most eps * sum_i r_i below
it. ``eps`` has the units of the row coefficients a_i (for the arm's b_D row: rad/s, as
a = -qd); it sets the width of the rounded corner.
"""

from __future__ import annotations

import casadi as ca


def smooth_abs(s: ca.SX, eps: float) -> ca.SX:
    """sqrt(s^2 + eps^2) - eps: smooth, 0 at 0, within eps below |s|, for eps > 0."""
    return ca.sqrt(s * s + eps * eps) - eps


def smooth_reach(a: ca.SX, lower: ca.SX, upper: ca.SX, eps: float) -> ca.SX:
    """A smooth lower bound on max over the box of a.u (all (q, 1)); exact for eps -> 0."""
    mid, half = 0.5 * (lower + upper), 0.5 * (upper - lower)
    return ca.dot(a, mid) + ca.dot(half, smooth_abs(a, eps))


def check_eps(eps: float | None) -> float | None:
    """None (eq. 18's kinked box term) or a finite eps > 0."""
    if eps is None:
        return None
    if isinstance(eps, bool) or not isinstance(eps, (int, float)):
        raise TypeError(f"smooth_eps must be None or a number > 0, got {eps!r}")
    eps = float(eps)
    if not (eps > 0 and eps < float("inf")):
        raise ValueError(f"smooth_eps must be a finite number > 0 (units of a), got {eps!r}")
    return eps
