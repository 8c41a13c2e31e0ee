"""The sweep syntax of a bench file: ``[[sweep]]`` grids of dotted overrides, expanded to cells.

A bench file may add, beside (or instead of) its ``scenarios`` x ``formulations`` matrix, any
number of sweep tables::

    [[sweep]]
    scenario = "paper_circle"             # or scenarios = [...]: names or paths
    formulations = ["paper_pinv", "qp_qpsolvers_daqp"]   # or formulation = "..."
    [sweep.grid]                          # every combination of the lists below
    "scenario.terrain.seed" = [0, 1, 2]   # a dotted key of the scenario file ...
    "formulation.gains.kappa" = [4.0, 8.0]   # ... or of the formulation file
    "scenario.path.start_angle" = [5.15]  # one value: the same for every cell

A grid key is ``scenario.`` or ``formulation.`` then the dotted path of a field in that file
(TOML tables, created when the file has none); its value is a non-empty list of distinct
scalars (integers, floats, strings, booleans). Each combination of a scenario (formulation)
and the values of its ``scenario.`` (``formulation.``) keys is a *variant*: the file's table
with those fields replaced, validated by the file's own parser (a bad value or a misspelt
field is an error naming the bench file, the sweep and the key) and renamed
``<name>_<label><value>...`` over the keys with more than one value (``label``: the key's
last segment, or its whole dotted path when two such keys end alike), e.g.
``paper_circle_seed3`` and ``qp_qpsolvers_daqp_kappa4``. The sweep's cells are every
scenario variant x every formulation variant, in that order (scenario-major, keys in file
order). Variant names must be unique over the bench file (a name meaning two different
variants is an error), as must cells.

The worker rebuilds a variant from its file and overrides (:func:`load_variant`), so a
variant travels as ``(file, overrides)``; ``results.csv`` records the overrides of each row
in its ``overrides`` column (``scenario.terrain.seed=3;formulation.gains.kappa=4``), and a
resumed bench refuses a row whose overrides differ from its run's (a single-valued key
edited keeps the names: :func:`hybrid_qp.bench.matrix.run_bench`).
"""

from __future__ import annotations

import copy
import itertools
import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from hybrid_qp.config import Fields, check_name, read_toml
from hybrid_qp.exceptions import ConfigError, FormulationError, ScenarioError

__all__ = ["KINDS", "Override", "Sweep", "apply_overrides", "format_overrides",
           "load_variant", "parse_sweep", "variant_name", "variants"]

KINDS = ("scenario", "formulation")
"""The files a grid key can address (its first segment)."""

Override = tuple[str, Any]
"""``(dotted key inside the file, value)``, e.g. ``("terrain.seed", 3)``."""

Scalar = int | float | str | bool


@dataclass(frozen=True)
class Sweep:
    """One ``[[sweep]]`` table, validated (values not yet applied to any file).

    Attributes:
        field: Where it is in the bench file (``sweep[0]``), for messages.
        scenarios, formulations: The specs (names or paths) as written.
        grid: ``{kind: ((key, (value, ...)), ...)}`` for kind in :data:`KINDS`, in file order.
        scenario_key, formulation_key: The field each list was given in (``scenario`` or
            ``scenarios``, ...), for messages.
    """

    field: str
    scenarios: tuple[str, ...]
    formulations: tuple[str, ...]
    grid: dict[str, tuple[tuple[str, tuple[Scalar, ...]], ...]]
    scenario_key: str = "scenarios"
    formulation_key: str = "formulations"

    def spec_field(self, kind: str, k: int) -> str:
        """The bench-file field of the ``k``-th scenario/formulation spec."""
        key = self.scenario_key if kind == "scenario" else self.formulation_key
        return f"{self.field}.{key}" + (f"[{k}]" if key.endswith("s") else "")


def _one_or_many(f: Fields, one: str, many: str) -> tuple[str, ...]:
    if f.has(one) and f.has(many):
        raise f.fail(one, f"give {one} = \"...\" or {many} = [...], not both", f.data[one])
    if f.has(one):
        return (f.str(one),)
    items = f.str_list(many)
    if not items:
        raise f.fail(many, "the list is empty", [])
    return tuple(items)


def parse_sweep(f: Fields) -> Sweep:
    """Validate one ``[[sweep]]`` table (module docstring).

    Raises:
        ScenarioError: naming the bench file and the field (``sweep[0].grid.<key>``): a key
            without a ``scenario.``/``formulation.`` prefix or with an empty segment, a value
            that is not a non-empty list of distinct scalars, unknown fields.
    """
    scenarios = _one_or_many(f, "scenario", "scenarios")
    formulations = _one_or_many(f, "formulation", "formulations")
    g = f.table("grid", {})
    grid: dict[str, list[tuple[str, tuple[Scalar, ...]]]] = {k: [] for k in KINDS}
    for key, values in g.data.items():
        kind, _, rest = key.partition(".")
        if kind not in KINDS or not rest:
            raise g.fail(key, "a grid key is 'scenario.<field>' or 'formulation.<field>' "
                         "(a dotted path inside that file), e.g. 'scenario.terrain.seed'", key)
        if any(not part for part in rest.split(".")):
            raise g.fail(key, "empty segment in the dotted key", key)
        if rest == "name":
            raise g.fail(key, "a variant's name is made from its values (module docstring); "
                         "it cannot be swept", key)
        if not isinstance(values, list) or not values:
            raise g.fail(key, "expected a non-empty list of values", values)
        for v in values:
            if not isinstance(v, (int, float, str, bool)) or (
                    isinstance(v, float) and not math.isfinite(v)):
                raise g.fail(key, f"values must be finite numbers, strings or booleans, got "
                             f"{v!r}", v)
        seen: list[Any] = []
        for v in values:
            if any(type(v) is type(s) and v == s for s in seen):
                raise g.fail(key, f"the value {v!r} is listed twice", values)
            seen.append(v)
        grid[kind].append((rest, tuple(values)))
    f.check_unknown()
    return Sweep(field=f.path, scenarios=scenarios, formulations=formulations,
                 grid={k: tuple(v) for k, v in grid.items()},
                 scenario_key="scenario" if f.has("scenario") else "scenarios",
                 formulation_key="formulation" if f.has("formulation") else "formulations")


def _value_label(v: Scalar) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, float):
        return format(v, "g")
    return str(v)


def variants(grid: Sequence[tuple[str, Sequence[Scalar]]]
             ) -> list[tuple[tuple[Override, ...], str]]:
    """Every combination of ``grid``'s values, with its name suffix, in grid order.

    Returns:
        ``[(overrides, suffix), ...]``: the last key varies fastest; ``suffix`` is
        ``_<label><value>`` over the keys with more than one value ("" when none varies).
    """
    varying = [k for k, vals in grid if len(vals) > 1]
    last = [k.rsplit(".", 1)[-1] for k in varying]
    label = {k: (k if last.count(k.rsplit(".", 1)[-1]) > 1 else k.rsplit(".", 1)[-1])
             for k in varying}
    out = []
    for combo in itertools.product(*(vals for _, vals in grid)):
        ov = tuple((k, v) for (k, _), v in zip(grid, combo, strict=True))
        suffix = "".join(f"_{label[k]}{_value_label(v)}" for k, v in ov if k in label)
        out.append((ov, suffix))
    return out


def variant_name(base: str, suffix: str, source: str, field: str) -> str:
    """``base + suffix``, checked as a name (:func:`hybrid_qp.config.check_name`)."""
    return check_name(base + suffix, source, field, ScenarioError)


def apply_overrides(data: dict[str, Any], overrides: Sequence[Override]) -> dict[str, Any]:
    """A deep copy of the TOML table ``data`` with each dotted field set.

    Raises:
        KeyError: naming the key whose path runs through a value that is not a table
            (callers turn it into a ConfigError naming their file).
    """
    out = copy.deepcopy(data)
    for key, value in overrides:
        node = out
        parts = key.split(".")
        for i, part in enumerate(parts[:-1]):
            nxt = node.setdefault(part, {})
            if not isinstance(nxt, dict):
                raise KeyError(f"{'.'.join(parts[:i + 1])} is a {type(nxt).__name__}, not a "
                               f"table, so {key!r} cannot be set")
            node = nxt
        node[parts[-1]] = value
    return out


def format_overrides(overrides: Sequence[Override]) -> str:
    """``key=value;key=value`` (the ``overrides`` column of results.csv)."""
    return ";".join(f"{k}={_value_label(v)}" for k, v in overrides)


def load_variant(kind: str, file: str | Path, overrides: Sequence[Override], name: str) -> Any:
    """The scenario (``kind="scenario"``) or formulation file ``file`` with ``overrides``
    applied and ``name`` as its name, parsed by its own parser (relative paths inside it
    still resolve against its directory).

    Returns:
        A :class:`~hybrid_qp.sim.scenario.Scenario` or a
        :class:`~hybrid_qp.control.formulation.FormulationConfig`.

    Raises:
        ScenarioError / FormulationError (ConfigError): the parser's error, naming ``file``
            and the field.
    """
    path = Path(file)
    if kind == "scenario":
        from hybrid_qp.sim.scenario import parse_scenario as parse
        error: type[ConfigError] = ScenarioError
    elif kind == "formulation":
        from hybrid_qp.control.formulation import parse_formulation as parse
        error = FormulationError
    else:
        raise ValueError(f"kind must be one of {KINDS}, got {kind!r}")
    data = read_toml(path, error)
    try:
        data = apply_overrides(data, [*overrides, ("name", name)])
    except KeyError as exc:
        raise error(str(exc.args[0]), path, None) from None
    return parse(data, path)
