"""Small geometry helpers: 3-D vectors on hot paths (numpy's generic ``cross`` costs ~15 us)
and the 2-D convex hull of support points."""

from __future__ import annotations

import numpy as np

__all__ = ["convex_hull", "cross3", "skew"]

_FLOAT_ROWS = 24  # cross3 computes up to this many input numbers on Python floats


def _cross_rows(A: list[list[float]], B: list[list[float]]) -> list[list[float]]:
    """Row-wise ``a x b`` of equally long lists of 3-lists (or one row against many)."""
    if len(A) == 1 and len(B) > 1:
        A = A * len(B)
    elif len(B) == 1 and len(A) > 1:
        B = B * len(A)
    return [[a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0]
            for (a0, a1, a2), (b0, b1, b2) in zip(A, B)]


def cross3(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """``a x b`` for (3,) or broadcastable (..., 3) arrays, same result as ``np.cross``."""
    a = np.asarray(a, dtype=float)
    b = np.asarray(b, dtype=float)
    if a.ndim == 1 and b.ndim == 1:  # on Python floats: the same roundings, no numpy calls
        return np.array(_cross_rows([a.tolist()], [b.tolist()])[0])
    if a.ndim <= 2 and b.ndim <= 2 and a.size and b.size \
            and a.size + b.size <= _FLOAT_ROWS:  # a few rows: floats too
        A = a.tolist() if a.ndim == 2 else [a.tolist()]
        B = b.tolist() if b.ndim == 2 else [b.tolist()]
        if len(A) == len(B) or 1 in (len(A), len(B)):
            return np.array(_cross_rows(A, B))
    out = np.empty(np.broadcast_shapes(a.shape, b.shape))
    ax, ay, az = a[..., 0], a[..., 1], a[..., 2]
    bx, by, bz = b[..., 0], b[..., 1], b[..., 2]
    out[..., 0] = ay * bz - az * by
    out[..., 1] = az * bx - ax * bz
    out[..., 2] = ax * by - ay * bx
    return out


def skew(v: np.ndarray) -> np.ndarray:
    """The 3x3 matrix ``[v]x`` with ``[v]x w = v x w``."""
    return np.array([[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]])


def convex_hull(points: np.ndarray) -> list[tuple[float, float]]:
    """Convex hull, counter-clockwise, of (k, 2) points (monotone chain)."""
    pts = sorted({(float(x), float(y)) for x, y in points})
    if len(pts) <= 2:
        return pts

    def half(seq: list[tuple[float, float]]) -> list[tuple[float, float]]:
        out: list[tuple[float, float]] = []
        for p in seq:
            while len(out) >= 2 and ((out[-1][0] - out[-2][0]) * (p[1] - out[-2][1])
                                     - (out[-1][1] - out[-2][1]) * (p[0] - out[-2][0])) <= 0:
                out.pop()
            out.append(p)
        return out

    return half(pts)[:-1] + half(pts[::-1])[:-1]
