"""Sampled height grids: :class:`GridTerrain` and its three file formats.

Conventions (owned here):

* A grid is ``xs`` (nx,), ``ys`` (ny,) [m] and heights ``Z`` (ny, nx) [m] with
  ``Z[j, i] = h(xs[i], ys[j])`` in W. Axes must be strictly increasing, with at least
  :data:`MIN_GRID_POINTS` = 4 points each (cubic spline); every value must be finite,
  heights within ``|z| <= MAX_TERRAIN_HEIGHT = 10`` m and axis values within ``|x| <=
  MAX_TERRAIN_EXTENT = 1e4`` m (:mod:`~hybrid_qp.sim.terrain.base`).
* It is interpolated by a cubic interpolating spline (C2 inside the grid). Outside the grid
  the height is clamped to the border value: ``h(x, y) = h(clip(x), clip(y))``, so the
  gradient component along a clamped axis is 0 there (the surface is C0 across the grid
  border).
* Grid files (:func:`load_grid`, :func:`save_grid`), chosen by suffix:

  - ``.npz`` with three arrays ``xs`` (nx,), ``ys`` (ny,) and ``Z`` (ny, nx);
  - ``.npy`` holding one **bordered** (ny+1, nx+1) array ``A``: ``A[0, 1:] = xs``,
    ``A[1:, 0] = ys``, ``A[1:, 1:] = Z``; the corner ``A[0, 0]`` is ignored (write 0);
  - ``.csv``: the same bordered layout as comma-separated UTF-8 text (a byte-order mark is
    accepted); blank lines and lines starting with ``#`` are skipped.

  A bad file raises :class:`~hybrid_qp.exceptions.TerrainError` naming the file and the
  problem.
* ``kind = "grid"`` TOML key: ``file``, relative to the scenario's directory.
"""

from __future__ import annotations

import tokenize
import zipfile
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.interpolate import RectBivariateSpline

from hybrid_qp.config import read_text
from hybrid_qp.exceptions import TerrainError
from hybrid_qp.sim.terrain.base import (
    MAX_TERRAIN_EXTENT,
    MAX_TERRAIN_HEIGHT,
    FloatOrArray,
    Terrain,
    TerrainBase,
    as_output,
    as_xy,
)
from hybrid_qp.sim.terrain.registry import TerrainTable

# What reading a corrupt .npy/.npz can raise (zipfile raises NotImplementedError for an
# archive that names an unknown zip version or compression method)
_UNREADABLE = (OSError, ValueError, EOFError, zipfile.BadZipFile, NotImplementedError,
               tokenize.TokenError, SyntaxError, MemoryError)

__all__ = ["GRID_FORMATS", "MIN_GRID_POINTS", "GridTerrain", "grid_from_table", "load_grid",
           "read_grid", "save_grid", "validate_grid"]

MIN_GRID_POINTS = 4
"""Fewest samples per grid axis (a cubic spline needs 4)."""
GRID_FORMATS: tuple[str, ...] = (".npz", ".npy", ".csv")

_NPZ_NAMES = ("xs", "ys", "Z")
_BORDERED_NAMES = ("x axis (first row)", "y axis (first column)", "heights")


def _describe_bad(arr: NDArray[Any]) -> str | None:
    bad = ~np.isfinite(arr)
    if not bad.any():
        return None
    idx = tuple(int(i) for i in np.argwhere(bad)[0])
    kind = "NaN" if np.isnan(arr[idx]) else "inf"
    where = f"index {idx[0]}" if len(idx) == 1 else f"row {idx[0]}, column {idx[1]}"
    return f"contains {kind} at {where} ({int(bad.sum())} non-finite value(s))"


def _describe_out_of_range(arr: NDArray[np.float64], bound: float) -> str | None:
    out = np.abs(arr) > bound
    if not out.any():
        return None
    idx = tuple(int(i) for i in np.argwhere(out)[0])
    where = f"index {idx[0]}" if len(idx) == 1 else f"row {idx[0]}, column {idx[1]}"
    return (f"value {float(arr[idx])!r} at {where} outside the range [{-bound!r}, {bound!r}] "
            f"m ({int(out.sum())} value(s) outside)")


def validate_grid(xs: ArrayLike, ys: ArrayLike, Z: ArrayLike, source: str | Path | None = None,
                  names: Sequence[str] = _NPZ_NAMES
                  ) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """Check a height grid and return it as float arrays.

    Args:
        xs: x samples (nx,) [m], strictly increasing, ``nx >= 4``.
        ys: y samples (ny,) [m], strictly increasing, ``ny >= 4``.
        Z: Heights (ny, nx) [m], ``Z[j, i] = h(xs[i], ys[j])``, finite.
        source: Name used in error messages (the grid file).
        names: Names of the three arrays in messages.

    Raises:
        TerrainError: naming ``source``, the array and the problem.
    """
    src = str(source) if source is not None else "<grid>"
    arrays = []
    for name, a, ndim in zip(names, (xs, ys, Z), (1, 1, 2)):
        arr = np.asarray(a)
        if not (np.issubdtype(arr.dtype, np.integer) or np.issubdtype(arr.dtype, np.floating)):
            raise TerrainError(f"non-numeric data (dtype {arr.dtype})", src, name)
        if arr.ndim != ndim:
            raise TerrainError(f"wrong shape: expected a {ndim}-D array, got shape {arr.shape}",
                               src, name)
        arrays.append(arr.astype(float))
    xa, ya, za = arrays
    if za.shape != (ya.size, xa.size):
        raise TerrainError(f"wrong shape: {names[2]} has shape {za.shape}, expected "
                           f"(len({names[1]}), len({names[0]})) = ({ya.size}, {xa.size})",
                           src, names[2])
    for name, arr, bound in zip(names, arrays, (MAX_TERRAIN_EXTENT, MAX_TERRAIN_EXTENT,
                                                MAX_TERRAIN_HEIGHT)):
        msg = _describe_bad(arr) or _describe_out_of_range(arr, bound)
        if msg:
            raise TerrainError(msg, src, name)
    for name, arr in zip(names[:2], arrays[:2]):
        if arr.size < MIN_GRID_POINTS:
            raise TerrainError(f"too few points: {arr.size}; cubic interpolation needs at "
                               f"least {MIN_GRID_POINTS} per axis", src, name)
        d = np.diff(arr)
        if (d == 0).any():
            i = int(np.argmax(d == 0))
            raise TerrainError(f"repeated value {float(arr[i])!r} at indices {i} and {i + 1}; the "
                               "axis must be strictly increasing", src, name)
        if (d < 0).any():
            i = int(np.argmax(d < 0))
            raise TerrainError(f"not monotonic: value {float(arr[i + 1])!r} at index {i + 1} "
                               f"< {float(arr[i])!r} at index {i}; the axis must be strictly "
                               "increasing", src, name)
    return xa, ya, za


class GridTerrain(TerrainBase):
    """A sampled height map interpolated by a bicubic spline (C2 inside the grid).

    Outside ``[xs[0], xs[-1]] x [ys[0], ys[-1]]`` the height is clamped to the border
    value, ``h(clip(x), clip(y))``, and the gradient component along each clamped axis is 0.

    Args:
        xs: x samples (nx,) [m], strictly increasing, ``nx >= 4``.
        ys: y samples (ny,) [m], strictly increasing, ``ny >= 4``.
        Z: Heights (ny, nx) [m], ``Z[j, i] = h(xs[i], ys[j])``.
        source: Name used in error messages (the grid file, if any).
    """

    def __init__(self, xs: ArrayLike, ys: ArrayLike, Z: ArrayLike, *,
                 source: str | Path | None = None) -> None:
        self.xs, self.ys, self.Z = validate_grid(xs, ys, Z, source)
        self.source = str(source) if source is not None else None
        # RectBivariateSpline wants z[i, j] = h(x[i], y[j]); s=0 interpolates exactly.
        self._spline = RectBivariateSpline(self.xs, self.ys, self.Z.T, kx=3, ky=3, s=0.0)

    def __repr__(self) -> str:
        return (f"GridTerrain({self.xs.size}x{self.ys.size}, x in [{self.xs[0]}, "
                f"{self.xs[-1]}], y in [{self.ys[0]}, {self.ys[-1]}])")

    @classmethod
    def from_terrain(cls, terrain: Terrain, xs: ArrayLike, ys: ArrayLike) -> GridTerrain:
        """Sample ``terrain`` on the grid ``xs`` x ``ys`` [m]."""
        xa, ya = np.asarray(xs, dtype=float), np.asarray(ys, dtype=float)
        Z = np.asarray(terrain.height(xa[None, :], ya[:, None]), dtype=float)
        return cls(xa, ya, Z)

    @property
    def bounds(self) -> tuple[float, float, float, float]:
        """(xmin, xmax, ymin, ymax) [m] of the grid."""
        return (float(self.xs[0]), float(self.xs[-1]), float(self.ys[0]), float(self.ys[-1]))

    def _clamped(self, x: ArrayLike, y: ArrayLike
                 ) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.bool_],
                            NDArray[np.bool_], bool]:
        xa, ya, scalar = as_xy(x, y)
        xc = np.clip(xa, self.xs[0], self.xs[-1])
        yc = np.clip(ya, self.ys[0], self.ys[-1])
        return xc, yc, xc == xa, yc == ya, scalar

    def height(self, x: ArrayLike, y: ArrayLike) -> FloatOrArray:
        xc, yc, _, _, scalar = self._clamped(x, y)
        h = self._spline.ev(xc.ravel(), yc.ravel()).reshape(xc.shape)
        return as_output(h, scalar)

    def gradient(self, x: ArrayLike, y: ArrayLike) -> tuple[FloatOrArray, FloatOrArray]:
        xc, yc, in_x, in_y, scalar = self._clamped(x, y)
        gx = self._spline.ev(xc.ravel(), yc.ravel(), dx=1).reshape(xc.shape) * in_x
        gy = self._spline.ev(xc.ravel(), yc.ravel(), dy=1).reshape(xc.shape) * in_y
        return as_output(gx, scalar), as_output(gy, scalar)

    def save(self, path: str | Path) -> None:
        """Write the grid samples to ``path`` (format from the suffix, see module doc)."""
        save_grid(path, self.xs, self.ys, self.Z)


def _suffix(p: Path) -> str:
    suffix = p.suffix.lower()
    if suffix not in GRID_FORMATS:
        raise TerrainError(f"unknown grid format {p.suffix!r}; expected one of: "
                           + ", ".join(GRID_FORMATS), p)
    return suffix


def _split_bordered(A: NDArray[Any], p: Path
                    ) -> tuple[NDArray[Any], NDArray[Any], NDArray[Any]]:
    if A.ndim != 2 or A.shape[0] < 2 or A.shape[1] < 2:
        raise TerrainError(f"wrong shape: expected a bordered 2-D array of shape "
                           f"(ny+1, nx+1) (first row: x axis, first column: y axis), got "
                           f"shape {A.shape}", p)
    return A[0, 1:], A[1:, 0], A[1:, 1:]


def _parse_csv(text: str, p: Path) -> NDArray[np.float64]:
    """Rows of comma-separated numbers; ``#`` starts a comment, blank lines are skipped."""
    rows: list[list[float]] = []
    for lineno, line in enumerate(text.splitlines(), start=1):
        body = line.split("#", 1)[0].strip()
        if not body:
            continue
        cells = [c.strip() for c in body.split(",")]
        vals = []
        for k, c in enumerate(cells):
            try:
                vals.append(float(c))
            except ValueError:
                raise TerrainError(f"cannot parse CSV: line {lineno}, column {k + 1}: "
                                   f"{c!r} is not a number", p) from None
        if rows and len(vals) != len(rows[0]):
            raise TerrainError(f"cannot parse CSV: line {lineno} has {len(vals)} values, the "
                               f"first row has {len(rows[0])}", p)
        rows.append(vals)
    if not rows:
        raise TerrainError("empty file (no data rows)", p)
    return np.array(rows, dtype=float)


def read_grid(path: str | Path
              ) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """Read and validate a grid file (``.npz``, ``.npy`` or ``.csv``; see module doc).

    Returns:
        ``(xs (nx,), ys (ny,), Z (ny, nx))`` [m].

    Raises:
        TerrainError: naming the file and the problem (missing, unreadable, empty, not
            parseable, wrong shape, NaN/inf, too few points, axes not strictly increasing).
    """
    p = Path(path)
    suffix = _suffix(p)
    try:
        size = p.stat().st_size
    except FileNotFoundError:
        raise TerrainError("file not found", p) from None
    except (OSError, ValueError) as exc:  # ValueError: e.g. an embedded null byte
        raise TerrainError(f"cannot read file ({exc})", p) from None
    if p.is_dir():
        raise TerrainError("cannot read file (is a directory)", p)
    if size == 0:
        raise TerrainError("empty file", p)
    if suffix == ".csv":
        text = read_text(p, TerrainError)
        return validate_grid(*_split_bordered(_parse_csv(text, p), p), p, _BORDERED_NAMES)
    magic = {".npy": (b"\x93NUMPY", "no NUMPY header"), ".npz": (b"PK", "not a zip archive")}
    try:
        with p.open("rb") as fh:
            head = fh.read(6)
    except OSError as exc:
        raise TerrainError(f"cannot read file ({exc})", p) from None
    if not head.startswith(magic[suffix][0]):
        raise TerrainError(f"cannot read file: not a valid {suffix} file "
                           f"({magic[suffix][1]})", p)
    try:
        loaded = np.load(p, allow_pickle=False)
    except _UNREADABLE as exc:  # numpy's header parser tokenizes the dict
        raise TerrainError(f"cannot read file: not a valid {suffix} file ({exc})", p) from None
    if suffix == ".npy":
        if not (np.issubdtype(loaded.dtype, np.integer)
                or np.issubdtype(loaded.dtype, np.floating)):
            raise TerrainError(f"non-numeric data (dtype {loaded.dtype})", p)
        return validate_grid(*_split_bordered(loaded, p), p, _BORDERED_NAMES)
    with loaded:
        found = sorted(loaded.files)
        for name in _NPZ_NAMES:
            if name not in found:
                listed = ", ".join(found) or "none"
                raise TerrainError(f"missing array {name!r} (found: {listed}); expected "
                                   "arrays xs, ys, Z", p)
        unknown = [n for n in found if n not in _NPZ_NAMES]
        if unknown:
            raise TerrainError(f"unknown array(s) {', '.join(unknown)}; expected exactly "
                               "xs, ys, Z", p)
        try:
            xs, ys, Z = (loaded[n] for n in _NPZ_NAMES)
        except _UNREADABLE as exc:
            raise TerrainError(f"cannot read file: corrupt .npz archive ({exc})", p) from None
    return validate_grid(xs, ys, Z, p, _NPZ_NAMES)


def load_grid(path: str | Path) -> GridTerrain:
    """Load a grid file as a :class:`GridTerrain` (formats in the module docstring)."""
    xs, ys, Z = read_grid(path)
    return GridTerrain(xs, ys, Z, source=path)


def save_grid(path: str | Path, xs: ArrayLike, ys: ArrayLike, Z: ArrayLike) -> None:
    """Write a grid (validated first) to ``path``; the suffix picks the format.

    CSV values are written with 17 significant digits, so every format round-trips exactly.
    """
    p = Path(path)
    suffix = _suffix(p)
    xa, ya, za = validate_grid(xs, ys, Z, p)
    if suffix == ".npz":
        np.savez(p, xs=xa, ys=ya, Z=za)
        return
    A = np.zeros((ya.size + 1, xa.size + 1))
    A[0, 1:], A[1:, 0], A[1:, 1:] = xa, ya, za
    if suffix == ".npy":
        np.save(p, A)
    else:
        np.savetxt(p, A, delimiter=",", fmt="%.17g",
                   header="hybrid_qp terrain grid: first row = x axis [m] (corner ignored), "
                          "first column = y axis [m], rest = heights z[y, x] [m]")



def grid_from_table(table: TerrainTable) -> GridTerrain:
    """The ``kind = "grid"`` terrain: ``file``, relative to ``table.base_dir``.

    Raises:
        TerrainError: naming the table's ``file`` field, with the grid file's own error.
    """
    f = table.fields
    file = f.file_path("file")
    try:
        return load_grid(table.base_dir / file)
    except TerrainError as exc:
        raise f.fail("file", str(exc), file) from None
