"""Keep-flat zones: regions of the ground plane that no bump support may enter.

A zone is a :class:`FlatDisc` or a :class:`FlatAnnulus` (a full ring or an angular sector
of one); lengths [m] in W's xy plane, angles [rad] as polar angles about the zone's centre,
counter-clockwise from +x. Each zone gives ``distance(px, py)`` [m] from a point to the
zone (0 inside), which the bump generators compare with a candidate bump's radius.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from hybrid_qp.sim.terrain.checks import ArgErrorBuilder, arg_error, is_real

__all__ = ["FlatAnnulus", "FlatDisc", "FlatZone", "flat_zones"]


@dataclass(frozen=True)
class FlatDisc:
    """A disc that must stay flat: no bump support may enter it.

    Attributes:
        x: Centre x [m].
        y: Centre y [m].
        radius: Radius [m] (>= 0).
    """

    x: float
    y: float
    radius: float

    def __post_init__(self) -> None:
        err = arg_error("FlatDisc")
        for name in ("x", "y", "radius"):
            if not is_real(getattr(self, name)):
                raise err(name, f"expected a finite number, got {getattr(self, name)!r}",
                          getattr(self, name))
        if self.radius < 0.0:
            raise err("radius", f"must be >= 0, got {self.radius!r}", self.radius)

    def distance(self, px: float, py: float) -> float:
        """Distance [m] from (px, py) to the disc (0 inside)."""
        return max(math.hypot(px - self.x, py - self.y) - self.radius, 0.0)


def _segment_distance(px: float, py: float, ax: float, ay: float, bx: float, by: float) -> float:
    """Distance from point p to segment ab."""
    ux, uy = bx - ax, by - ay
    L2 = ux * ux + uy * uy
    s = 0.0 if L2 == 0.0 else min(max(((px - ax) * ux + (py - ay) * uy) / L2, 0.0), 1.0)
    return math.hypot(px - ax - s * ux, py - ay - s * uy)


@dataclass(frozen=True)
class FlatAnnulus:
    """An annulus, or an angular sector of one, that must stay flat.

    Attributes:
        center: (x, y) of the annulus centre [m].
        r_in: Inner radius [m] (>= 0).
        r_out: Outer radius [m] (> r_in).
        start: Sector start angle [rad], polar angle about ``center`` measured
            counter-clockwise from +x; ``None`` (with ``end``) for the full ring.
        end: Sector end angle [rad], ``start < end <= start + 2 pi``.
    """

    center: tuple[float, float]
    r_in: float
    r_out: float
    start: float | None = None
    end: float | None = None

    def __post_init__(self) -> None:
        err = arg_error("FlatAnnulus")
        c = self.center
        if (not isinstance(c, (tuple, list, np.ndarray)) or len(c) != 2
                or not all(is_real(v) for v in c)):
            raise err("center", f"expected (x, y) [m], got {c!r}", c)
        if not is_real(self.r_in) or self.r_in < 0.0:
            raise err("r_in", f"expected a finite number >= 0, got {self.r_in!r}", self.r_in)
        if not is_real(self.r_out) or self.r_out <= self.r_in:
            raise err("r_out", f"expected a finite number > r_in = {self.r_in}, got "
                      f"{self.r_out!r}", self.r_out)
        if (self.start is None) != (self.end is None):
            raise err("end", "give both start and end, or neither (full ring)", self.end)
        if self.start is not None and self.end is not None and not (
                is_real(self.start) and is_real(self.end)
                and 0.0 < self.end - self.start <= math.tau + 1e-12):
            raise err("end", f"expected start < end <= start + 2 pi [rad], got "
                      f"({self.start!r}, {self.end!r})", self.end)

    def contains_angle(self, phi: float) -> bool:
        """Whether polar angle ``phi`` [rad] lies in the sector (always for a full ring)."""
        if self.start is None or self.end is None:
            return True
        return (phi - self.start) % math.tau <= (self.end - self.start) + 1e-15

    def distance(self, px: float, py: float) -> float:
        """Distance [m] from (px, py) to the annular sector (0 inside)."""
        cx, cy = self.center
        rho = math.hypot(px - cx, py - cy)
        if (self.start is None or self.end is None
                or self.contains_angle(math.atan2(py - cy, px - cx))):
            return max(self.r_in - rho, rho - self.r_out, 0.0)
        # Outside the wedge the nearest point lies on one of the two radial edges.
        d = math.inf
        for a in (self.start, self.end):
            ca, sa = math.cos(a), math.sin(a)
            d = min(d, _segment_distance(px, py, cx + self.r_in * ca, cy + self.r_in * sa,
                                         cx + self.r_out * ca, cy + self.r_out * sa))
        return d


FlatZone = FlatDisc | FlatAnnulus


def flat_zones(keep_flat: Sequence[Any], err: ArgErrorBuilder) -> list[FlatZone]:
    """The zones of a ``keep_flat`` argument: ``(x, y, r)`` discs, FlatDisc or FlatAnnulus.

    Raises:
        TerrainError: built by ``err`` for ``keep_flat[k]``, on an entry of another form.
    """
    zones: list[FlatZone] = []
    for k, z in enumerate(keep_flat):
        if isinstance(z, (FlatDisc, FlatAnnulus)):
            zones.append(z)
        elif (isinstance(z, (tuple, list)) and len(z) == 3 and all(is_real(v) for v in z)
              and z[2] >= 0):
            zones.append(FlatDisc(float(z[0]), float(z[1]), float(z[2])))
        else:
            raise err(f"keep_flat[{k}]", "expected (x, y, r) with r >= 0, a FlatDisc or a "
                      f"FlatAnnulus, got {z!r}", z)
    return zones

