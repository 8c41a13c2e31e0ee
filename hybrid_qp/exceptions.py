"""Exceptions raised by hybrid_qp.

Every error a user can cause with a file or an argument is a :class:`HybridQPError`
subclass whose message names the file, the field and the offending value, so that the
CLI can print one clear line instead of a traceback.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

__all__ = [
    "HybridQPError",
    "ConfigError",
    "DescriptionError",
    "FormulationError",
    "ScenarioError",
    "TerrainError",
    "PartitionError",
    "StabilityError",
    "SolverNotFound",
    "SolverError",
    "QPProblemError",
    "OutputError",
]


class HybridQPError(Exception):
    """Root of every error raised by hybrid_qp."""


class ConfigError(HybridQPError, ValueError):
    """A configuration file (TOML) or a value in it is malformed.

    Attributes:
        source: File the value came from (or ``"<dict>"`` for in-memory data).
        field: Dotted path of the offending field, e.g. ``limbs[2].joints[0].lower``.
        value: The offending value (``None`` when the field is missing).
    """

    def __init__(self, message: str, source: str | Path | None = None,
                 field: str | None = None, value: Any = None) -> None:
        self.source = str(source) if source is not None else "<dict>"
        self.field = field
        self.value = value
        where = self.source + (f": {field}" if field else "")
        super().__init__(f"{where}: {message}")


class DescriptionError(ConfigError):
    """A robot description is malformed."""


class FormulationError(ConfigError):
    """A formulation file (controller + solver choice) is malformed."""


class ScenarioError(ConfigError):
    """A scenario or bench file is malformed."""


class TerrainError(ConfigError):
    """A terrain grid or terrain parameter is malformed."""


class PartitionError(ConfigError):
    """A quantity partition (eq. 10) is inconsistent with the model."""


class SolverNotFound(HybridQPError, KeyError):
    """An unknown or uninstalled QP backend was requested.

    Attributes:
        name: The requested name.
        available: Names that are installed and registered.
    """

    def __init__(self, name: str, available: list[str]) -> None:
        self.name = name
        self.available = list(available)
        super().__init__(name)

    def __str__(self) -> str:
        return (f"unknown or uninstalled solver {self.name!r}; available: "
                + ", ".join(self.available))


class SolverError(HybridQPError, RuntimeError):
    """A backend raised while solving; wraps the backend's own exception."""

    def __init__(self, solver: str, message: str) -> None:
        self.solver = solver
        super().__init__(f"solver {solver}: {message}")


class StabilityError(HybridQPError, ValueError):
    """Bad or degenerate input to a stability measure (:mod:`hybrid_qp.stability`).

    Attributes:
        argument: Name of the offending argument, e.g. ``"contacts_B"``, ``"R_world_B"``.
        value: The offending value, as given (or the degenerate part of it).
    """

    def __init__(self, message: str, argument: str, value: Any) -> None:
        self.argument = argument
        self.value = value
        super().__init__(message)


class QPProblemError(ConfigError):
    """A QP (``hybrid_qp.control.solvers.QPProblem``) or a warm start for it is malformed.

    Attributes:
        message: The bare text, without the ``source: field:`` prefix.
        source: ``"QPProblem"`` or the ``.npz`` file the problem was loaded from.
        field: The offending matrix or vector (``"P"``, ``"G"``, ``"lb"``, ``"warm_start"``).
        value: The offending value (a shape, an entry, a dtype; None when missing).
    """

    def __init__(self, message: str, source: str | Path | None = None,
                 field: str | None = None, value: Any = None) -> None:
        self.message = message
        super().__init__(message, source, field, value)


class OutputError(HybridQPError, OSError):
    """An output path cannot be used or written; nothing outside it was touched.

    Attributes:
        path: The offending path.
        action: What was being done (``"create the run directory"``, ...).
        reason: Why it failed (a refusal, or the operating system's error text).
    """

    def __init__(self, path: str | Path, action: str, reason: str) -> None:
        self.path = str(path)
        self.action = action
        self.reason = reason
        super().__init__(f"cannot {action} {self.path}: {reason}")
