"""Argument checks shared by the terrain constructors and generators.

A bad argument raises :class:`~hybrid_qp.exceptions.TerrainError` through an
:data:`ArgErrorBuilder`: called as ``build(name, message, value)`` it returns (does not
raise) the error. :func:`arg_error` builds one naming a Python function
(``"generate_bumps: n_bumps: ..."``); the TOML readers pass one naming the table's field
instead, so the same check reports in the caller's terms.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import numpy as np

from hybrid_qp.exceptions import ConfigError, TerrainError

__all__ = ["ArgErrorBuilder", "arg_error", "check_seed", "is_real"]

ArgErrorBuilder = Callable[[str, str, Any], ConfigError]
"""``build(name, message, value) -> error`` for argument (or field) ``name``."""


def arg_error(func: str) -> ArgErrorBuilder:
    """Error builder for a function's arguments: ``func: arg: message``."""
    def build(name: str, message: str, value: Any) -> ConfigError:
        return TerrainError(message, func, name, value)
    return build


def is_real(v: Any) -> bool:
    """Whether ``v`` is a finite real number (a bool is not)."""
    return (isinstance(v, (int, float, np.integer, np.floating)) and not isinstance(v, bool)
            and math.isfinite(float(v)))


def check_seed(seed: Any, err: ArgErrorBuilder) -> int:
    """``seed`` as an ``int``; it must be a non-negative integer."""
    if not isinstance(seed, (int, np.integer)) or isinstance(seed, bool) or seed < 0:
        raise err("seed", f"expected a non-negative integer, got {seed!r}", seed)
    return int(seed)
