"""2-D pose algebra shared by every process: (x, y, theta) in metres and radians, theta in (-pi, pi]."""
from __future__ import annotations

import math


def wrap_angle(a: float) -> float:
    """Angle wrapped to (-pi, pi]."""
    a = math.fmod(a + math.pi, 2.0 * math.pi)
    if a <= 0.0:
        a += 2.0 * math.pi
    return a - math.pi


def compose(a, b) -> tuple[float, float, float]:
    """Pose a (+) b: b expressed in a's frame, returned in a's parent frame."""
    ax, ay, at = a
    bx, by, bt = b
    c, s = math.cos(at), math.sin(at)
    return ax + c * bx - s * by, ay + s * bx + c * by, wrap_angle(at + bt)


def relative(a, b) -> tuple[float, float, float]:
    """Pose of b in a's frame (the inverse of compose: compose(a, relative(a, b)) == b)."""
    ax, ay, at = a
    bx, by, bt = b
    c, s = math.cos(at), math.sin(at)
    dx, dy = bx - ax, by - ay
    return c * dx + s * dy, -s * dx + c * dy, wrap_angle(bt - at)


def invert(a) -> tuple[float, float, float]:
    """The inverse pose: compose(a, invert(a)) == (0, 0, 0)."""
    return relative(a, (0.0, 0.0, 0.0))
