"""Terrain kinds: the table from a ``[terrain]`` table's ``kind`` name to its factory.

A factory reads the keys of its kind from a :class:`TerrainTable` and returns the terrain.
A new kind is one module (the terrain class and its factory) plus one
:func:`register_terrain` call; :func:`~hybrid_qp.sim.terrain.config.terrain_maps_from_config`
looks ``kind`` up in :data:`TERRAIN_FACTORIES` and an unknown name's error lists the
registered kinds, in registration order.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from hybrid_qp.config import Fields
from hybrid_qp.exceptions import TerrainError
from hybrid_qp.sim.terrain.base import Terrain

__all__ = ["TERRAIN_FACTORIES", "TerrainFactory", "TerrainTable", "register_terrain"]


@dataclass(frozen=True)
class TerrainTable:
    """A ``[terrain]`` table as a kind's factory receives it.

    Attributes:
        fields: The table; its getters raise :class:`~hybrid_qp.exceptions.TerrainError`
            naming the file and the field. The factory reads its kind's keys; ``kind``,
            ``angle_unit`` and ``map_error`` are the parser's, and the parser rejects any key
            left unread.
        base_dir: Directory that relative file paths in the table resolve against.
        angle_scale: Radians per unit of the table's angles: 1, or ``pi / 180`` when the
            table says ``angle_unit = "deg"``.
    """

    fields: Fields
    base_dir: Path
    angle_scale: float


TerrainFactory = Callable[[TerrainTable], Terrain]
"""``factory(table) -> Terrain`` for one kind."""

TERRAIN_FACTORIES: dict[str, TerrainFactory] = {}
"""Registered kinds, in registration order (fill it with :func:`register_terrain`)."""


def register_terrain(kind: str, factory: TerrainFactory, *, replace: bool = False) -> None:
    """Make ``kind = "<kind>"`` in a ``[terrain]`` table build its terrain with ``factory``.

    Args:
        kind: The name a scenario's ``[terrain]`` table gives as ``kind``.
        factory: ``factory(table: TerrainTable) -> Terrain``.
        replace: Allow replacing an existing registration.

    Raises:
        TerrainError: ``kind`` is not a non-empty string, or is already registered and
            ``replace`` is False.
    """
    if not isinstance(kind, str) or not kind:
        raise TerrainError(f"expected a non-empty string, got {kind!r}", "register_terrain",
                           "kind", kind)
    if kind in TERRAIN_FACTORIES and not replace:
        raise TerrainError(f"terrain kind {kind!r} is already registered (pass replace=True "
                           "to override)", "register_terrain", "kind", kind)
    TERRAIN_FACTORIES[kind] = factory
