"""Loading and validating TOML input.

:class:`Fields` wraps one TOML table with the file it came from and its dotted path, and
offers typed getters that raise the right :class:`~hybrid_qp.exceptions.ConfigError`
subclass naming the file, the field and the value. Every loader in hybrid_qp (robot
descriptions, formulations, scenarios, bench files) reads through it, so that no malformed
value ever reaches numpy.

Conventions:

* **Ranges.** Every number a loader reads has a physical range, given where it is read
  (``min``/``max``, each inclusive unless ``strict_min``/``strict_max``) and documented
  once in the loader's module docstring. A value outside it is rejected with a message that
  names the violated bound, the value and the whole range, e.g. ``dt: must be <= 1.0, got
  5.0 (range [1e-05, 1.0] s)``; a real value <= 0 for a positive range says ``must be >
  0.0``.
* **Names** (:meth:`Fields.name`, :func:`check_name`): the ``name`` of a scenario,
  formulation, bench or robot names directories and rows, so it is non-empty, at most
  :data:`MAX_NAME_LENGTH` characters, without path separators, ``..``, NUL or other control
  characters.
* **Seeds**: integers in [0, :data:`MAX_SEED`] = [0, 2^32 - 1].
* **Texts** (``description``): strings of at most :data:`MAX_TEXT_LENGTH` characters;
  **paths** (:meth:`Fields.file_path`): strings without NUL of at most :data:`MAX_PATH_LENGTH`.
* **Files**: UTF-8, with or without a byte-order mark (:func:`read_text`). Relative paths
  inside a file resolve against that file's directory (:func:`resolve_relative`).
"""

from __future__ import annotations

import math
import tomllib
from collections.abc import Iterator, Sequence
from pathlib import Path
from typing import Any

from hybrid_qp.exceptions import ConfigError

__all__ = [
    "MAX_NAME_LENGTH",
    "MAX_PATH_LENGTH",
    "MAX_SEED",
    "MAX_TEXT_LENGTH",
    "Fields",
    "bare_message",
    "check_name",
    "format_range",
    "is_path_spec",
    "range_violation",
    "read_text",
    "read_toml",
    "resolve_named_file",
    "resolve_relative",
]

MAX_NAME_LENGTH = 128
"""Longest ``name`` [characters] (it becomes a directory name and a table row key)."""
MAX_TEXT_LENGTH = 10_000
"""Longest free text (``description``) [characters]."""
MAX_PATH_LENGTH = 4096
"""Longest path value in a file [characters] (Linux's PATH_MAX)."""
MAX_SEED = 2**32 - 1
"""Largest random seed a file may give (every seed is an integer in [0, MAX_SEED])."""
_BOM = "\ufeff"


def read_text(path: str | Path, error: type[ConfigError] = ConfigError) -> str:
    """Read a UTF-8 text file, turning I/O and decoding errors into ``error`` naming it.

    A UTF-8 byte-order mark at the start (as some editors write) is dropped.
    """
    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise error("file not found", source=p) from None
    except (OSError, UnicodeDecodeError) as exc:
        raise error(f"cannot read file ({exc})", source=p) from None
    return text[1:] if text.startswith(_BOM) else text


def read_toml(path: str | Path, error: type[ConfigError] = ConfigError) -> dict[str, Any]:
    """Read a TOML file, turning I/O and syntax errors into ``error``.

    Syntax errors, nesting deeper than the parser's recursion limit and integer literals
    longer than Python's ``int_max_str_digits`` all become ``error`` naming the file.

    Args:
        path: File to read.
        error: ConfigError subclass to raise.

    Returns:
        The parsed table.
    """
    p = Path(path)
    text = read_text(p, error)
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise error(f"TOML syntax error: {exc}", source=p) from None
    except RecursionError:
        raise error("TOML nesting too deep (arrays or inline tables nested beyond "
                    "Python's recursion limit)", source=p) from None
    except ValueError as exc:  # e.g. an integer literal beyond int_max_str_digits
        raise error(f"TOML value error: {exc}", source=p) from None


_FLOAT_MAX = 1.7976931348623157e308
"""Largest finite float; TOML integers beyond it cannot be converted."""


def check_name(name: str, source: str | Path, field: str,
               error: type[ConfigError] = ConfigError) -> str:
    """``name`` if it is a valid name (module docstring), else ``error`` naming the field."""
    why = None
    if not name:
        why = "must not be empty"
    elif len(name) > MAX_NAME_LENGTH:
        why = f"is {len(name)} characters long (at most {MAX_NAME_LENGTH})"
    elif "/" in name or "\\" in name:
        why = "must not contain a path separator ('/' or '\\')"
    elif ".." in name or name == ".":
        why = "must not be '.' or contain '..'"
    elif any(ord(c) < 0x20 or ord(c) == 0x7F for c in name):
        why = "must not contain NUL or other control characters"
    if why is not None:
        raise error(f"invalid name {name[:40]!r}{'...' if len(name) > 40 else ''}: {why}",
                    source, field, name)
    return name


def bare_message(exc: ConfigError) -> str:
    """``exc``'s message without its ``source: field:`` prefix (to re-report it elsewhere)."""
    text = str(exc)
    head = exc.source + (f": {exc.field}" if exc.field else "") + ": "
    return text[len(head):] if text.startswith(head) else text


def is_path_spec(spec: str) -> bool:
    """Whether a file-or-name value is a path: it ends in ``.toml`` or has a separator."""
    return spec.endswith(".toml") or "/" in spec or "\\" in spec


def resolve_relative(spec: str, base_dir: Path | None) -> str:
    """A path value of a file, made absolute against the file's directory ``base_dir``.

    Names (no ``.toml`` suffix, no separator) and absolute paths are returned unchanged;
    ``base_dir`` None (in-memory data) leaves relative paths to the working directory.
    """
    if base_dir is None or not is_path_spec(spec):
        return spec
    p = Path(spec).expanduser()
    return str(p if p.is_absolute() else base_dir / p)


def resolve_named_file(name_or_path: str | Path, dirs: Sequence[Path], kind: str,
                       available: Sequence[str], error: type[ConfigError] = ConfigError,
                       listing: str = "available") -> Path:
    """Resolve a shipped name (``<dir>/<name>.toml`` in the first of ``dirs`` holding it) or a
    path (anything ending in ``.toml``, with a path separator, or an existing file) to a file.

    Raises:
        error: naming the CLI field ``kind``: an empty name, a NUL in it, a directory, or an
            unknown name (listing ``available``).
    """
    spec = str(name_or_path)

    def fail(message: str) -> ConfigError:
        return error(message, "<cli>", kind, spec)

    if not spec.strip():
        raise fail(f"empty {kind} name; {listing}: " + ", ".join(available))
    if "\0" in spec:
        raise fail(f"the {kind} name or path {_shown(spec)} contains a NUL character")
    if len(spec) > MAX_PATH_LENGTH:
        raise fail(f"the {kind} name or path is {len(spec)} characters long (at most "
                   f"{MAX_PATH_LENGTH})")
    p = Path(spec)
    try:
        is_dir, is_file = p.is_dir(), p.exists() and not p.is_dir()
    except OSError as exc:  # e.g. a component longer than the file system allows
        raise fail(f"cannot access {_shown(spec)} ({exc.strerror})") from None
    if is_path_spec(spec) or is_file:
        if is_dir:
            raise fail(f"{spec!r} is a directory, not a {kind} file")
        return p
    for d in dirs:  # a bare name; a directory of that name here does not hide a shipped file
        cand = d / f"{spec}.toml"
        try:
            if cand.is_file():
                return cand
        except OSError as exc:
            raise fail(f"cannot access {_shown(str(cand))} ({exc.strerror})") from None
    if is_dir:
        raise fail(f"{spec!r} is a directory, not a {kind} file")
    raise fail(f"unknown {kind} {_shown(spec)}; {listing}: " + ", ".join(available))


def _is_number(x: Any) -> bool:
    return isinstance(x, (int, float)) and not isinstance(x, bool)


def format_range(min: float | None, max: float | None, strict_min: bool = False,
                 strict_max: bool = False, unit: str = "") -> str:
    """``[min, max] unit`` with ``(``/``)`` for strict bounds and ``-inf``/``inf`` for none."""
    lo = "-inf" if min is None else repr(min)
    hi = "inf" if max is None else repr(max)
    text = f"{'(' if strict_min or min is None else '['}{lo}, {hi}" \
           f"{')' if strict_max or max is None else ']'}"
    return f"{text} {unit}" if unit else text


def range_violation(v: float, min: float | None, max: float | None, strict_min: bool = False,
                    strict_max: bool = False, unit: str = "") -> str | None:
    """The message for ``v`` outside the range (module docstring), None inside it."""
    if min is not None and (v <= min if strict_min else v < min):
        bound = f"{'>' if strict_min else '>='} {min!r}"
        if isinstance(v, float) and v <= 0.0 < min:  # a positive quantity
            bound = "> 0.0"
    elif max is not None and (v >= max if strict_max else v > max):
        bound = f"{'<' if strict_max else '<='} {max!r}"
    else:
        return None
    text = f"must be {bound}, got {v!r}"
    if min is not None and max is not None:
        text += f" (range {format_range(min, max, strict_min, strict_max, unit)})"
    elif unit:
        text += f" [{unit}]"
    return text


def _shown(v: Any) -> str:
    """``v`` for a message, at most about 200 characters (a huge array stays one short line)."""
    if isinstance(v, (list, tuple, dict)) and len(v) > 16:
        return f"a {type(v).__name__} of {len(v)} items"
    text = repr(v[:200] if isinstance(v, str) else v)
    return text if len(text) <= 200 else text[:200] + "..."


class Fields:
    """A TOML table with typed, validated getters.

    Args:
        data: The table.
        source: File name used in messages.
        path: Dotted path of this table inside the file ("" at top level).
        error: ConfigError subclass raised on bad input.
    """

    def __init__(self, data: Any, source: str | Path | None = None, path: str = "",
                 error: type[ConfigError] = ConfigError) -> None:
        self.source = str(source) if source is not None else "<dict>"
        self.path = path
        self.error = error
        if not isinstance(data, dict):
            raise self.error(f"expected a table, got {type(data).__name__}",
                             self.source, path or "<top>", data)
        self.data: dict[str, Any] = data
        self._used: set[str] = set()

    # -- helpers ---------------------------------------------------------------------
    def _f(self, key: str) -> str:
        return f"{self.path}.{key}" if self.path else key

    def fail(self, key: str, message: str, value: Any = None) -> ConfigError:
        """Build (not raise) the error for ``key``."""
        return self.error(message, self.source, self._f(key), value)

    def _to_float(self, key: str, x: Any) -> float:
        """``float(x)`` for a number ``x``; a ConfigError for integers beyond the float range."""
        try:
            return float(x)
        except OverflowError:
            raise self.fail(key, f"number too large: an integer of {x.bit_length()} bits "
                            f"exceeds the float range (|x| <= {_FLOAT_MAX:.4g})",
                            x) from None

    def has(self, key: str) -> bool:
        return key in self.data

    def _raw(self, key: str, default: Any, required: bool) -> Any:
        self._used.add(key)
        if key not in self.data:
            if required:
                raise self.fail(key, "missing required field")
            return default
        return self.data[key]

    # -- scalar getters ----------------------------------------------------------------
    def float(self, key: str, default: float | None = None, *, required: bool | None = None,
              min: float | None = None, max: float | None = None,
              strict_min: bool = False, strict_max: bool = False, unit: str = "") -> float:
        """A finite real number in a range (``strict_min``: ``> min``; ``strict_max``:
        ``< max``; ``unit`` only names the range in messages)."""
        req = default is None if required is None else required
        v = self._raw(key, default, req)
        if not _is_number(v):
            raise self.fail(key, f"expected a number, got {_shown(v)}", v)
        v = self._to_float(key, v)
        if not math.isfinite(v):
            raise self.fail(key, f"must be finite, got {v!r}", v)
        bad = range_violation(v, min, max, strict_min, strict_max, unit)
        if bad:
            raise self.fail(key, bad, v)
        return v

    def int(self, key: str, default: int | None = None, *, min: int | None = None,
            max: int | None = None) -> int:
        """An integer, optionally bounded (both bounds inclusive)."""
        v = self._raw(key, default, default is None)
        if not isinstance(v, int) or isinstance(v, bool):
            raise self.fail(key, f"expected an integer, got {_shown(v)}", v)
        bad = range_violation(v, min, max)
        if bad:
            raise self.fail(key, bad, v)
        return v

    def bool(self, key: str, default: bool | None = None) -> bool:
        v = self._raw(key, default, default is None)
        if not isinstance(v, bool):
            raise self.fail(key, f"expected true or false, got {_shown(v)}", v)
        return v

    def str(self, key: str, default: str | None = None, *,
            choices: Sequence[str] | None = None, max_length: int | None = None) -> str:
        """A string, optionally one of ``choices`` or at most ``max_length`` characters."""
        v = self._raw(key, default, default is None)
        if not isinstance(v, str):
            raise self.fail(key, f"expected a string, got {_shown(v)}", v)
        if choices is not None and v not in choices:
            raise self.fail(key, f"unknown value {_shown(v)}; expected one of: "
                            + ", ".join(choices), v)
        if max_length is not None and len(v) > max_length:
            raise self.fail(key, f"is {len(v)} characters long (at most {max_length})",
                            v)
        return v

    def name(self, key: str = "name", default: str | None = None) -> str:
        """A name (module docstring: non-empty, bounded, no separators, ``..`` or NUL)."""
        return check_name(self.str(key, default), self.source, self._f(key), self.error)

    def file_path(self, key: str, default: str | None = None) -> str:
        """A file path as written: a string without NUL, at most :data:`MAX_PATH_LENGTH`."""
        v = self.str(key, default, max_length=MAX_PATH_LENGTH)
        if "\0" in v:
            raise self.fail(key, f"the path {_shown(v)} contains a NUL character", v)
        return v

    def text(self, key: str = "description", default: str = "") -> str:
        """A free text of at most :data:`MAX_TEXT_LENGTH` characters."""
        return self.str(key, default, max_length=MAX_TEXT_LENGTH)

    def vector(self, key: str, default: Sequence[float] | None = None, *,
               length: int | None = None, min: float | None = None,
               max: float | None = None, unit: str = "") -> list[float]:
        """A list of finite numbers, optionally of fixed length, each in ``[min, max]``."""
        v = self._raw(key, default, default is None)
        if not isinstance(v, (list, tuple)):
            raise self.fail(key, f"expected a list of numbers, got {_shown(v)}", v)
        if length is not None and len(v) != length:
            raise self.fail(key, f"expected {length} numbers, got {len(v)}", v)
        out = []
        for k, x in enumerate(v):
            out.append(self._entry(f"{key}[{k}]", x, min, max, unit))
        return out

    def str_list(self, key: str, default: Sequence[str] | None = None) -> list[str]:
        v = self._raw(key, default, default is None)
        if not isinstance(v, (list, tuple)) or not all(isinstance(s, str) for s in v):
            raise self.fail(key, f"expected a list of strings, got {_shown(v)}", v)
        return list(v)

    def matrix(self, key: str, shape: tuple[int, int], default: Any = None, *,
               min: float | None = None, max: float | None = None,
               unit: str = "") -> list[list[float]]:
        """A nested list of finite numbers of the given shape, each in ``[min, max]``."""
        v = self._raw(key, default, default is None)
        if (not isinstance(v, (list, tuple)) or len(v) != shape[0]
                or not all(isinstance(r, (list, tuple)) and len(r) == shape[1] for r in v)):
            raise self.fail(key, f"expected a {shape[0]}x{shape[1]} matrix", v)
        return [[self._entry(f"{key}[{i}][{j}]", x, min, max, unit) for j, x in enumerate(r)]
                for i, r in enumerate(v)]

    def _entry(self, name: str, x: Any, min: float | None, max: float | None,
               unit: str) -> float:
        """One entry of a vector or matrix: a finite number in ``[min, max]``."""
        if not _is_number(x) or not math.isfinite(xf := self._to_float(name, x)):
            raise self.fail(name, f"expected a finite number, got {x!r}", x)
        bad = range_violation(xf, min, max, unit=unit)
        if bad:
            raise self.fail(name, bad, x)
        return xf

    # -- nested tables -----------------------------------------------------------------
    def table(self, key: str, default: dict[str, Any] | None = None) -> Fields:
        v = self._raw(key, default, default is None)
        if not isinstance(v, dict):
            raise self.fail(key, f"expected a table, got {_shown(v)}", v)
        return Fields(v, self.source, self._f(key), self.error)

    def tables(self, key: str, default: list[Any] | None = None) -> Iterator[Fields]:
        """An array of tables (``[[key]]``)."""
        v = self._raw(key, default, default is None)
        if not isinstance(v, list):
            raise self.fail(key, f"expected an array of tables, got {_shown(v)}", v)
        for k, item in enumerate(v):
            yield Fields(item, self.source, f"{self._f(key)}[{k}]", self.error)

    def check_unknown(self, allowed: Sequence[str] | None = None) -> None:
        """Raise on any key not read so far (or not in ``allowed``): typos are errors."""
        allowed_set = set(allowed) if allowed is not None else self._used
        for key in self.data:
            if key not in allowed_set:
                raise self.fail(key, "unknown field", self.data[key])
