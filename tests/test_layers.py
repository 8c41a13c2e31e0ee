"""The package's imports follow the documented flow: no module imports one downstream of it.

The order is written once, in the ``layers`` block of ``docs/architecture.md``: one line per
layer, lowest first, ``N name: module module ...`` (dotted names below ``hybrid_qp``; a
package name covers its submodules unless a longer entry names one). A module may import
from its own layer and the layers above it in that list (upstream), never from a later
one. ``never: A -> B`` lines forbid an import outright (e.g. the plant never sees a
controller). Every import counts: top-level, inside functions, under ``TYPE_CHECKING``.
"""

from __future__ import annotations

import ast
import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PKG = ROOT / "hybrid_qp"
DOC = ROOT / "docs" / "architecture.md"


def _layers() -> tuple[dict[str, int], list[tuple[str, str]]]:
    text = DOC.read_text(encoding="utf-8")
    m = re.search(r"```layers\n(.*?)```", text, re.S)
    assert m, "docs/architecture.md has no ```layers block"
    layer: dict[str, int] = {}
    never: list[tuple[str, str]] = []
    for line in m.group(1).splitlines():
        line = line.split("#", 1)[0].strip()
        if not line:
            continue
        if line.startswith("never:"):
            a, b = (s.strip() for s in line[len("never:"):].split("->"))
            never.append((a, b))
            continue
        head, mods = line.split(":", 1)
        n = int(head.split()[0])
        for mod in mods.split():
            assert mod not in layer, f"{mod} listed twice in the layers block"
            layer[mod] = n
    return layer, never


def _module_name(path: Path) -> str:
    rel = path.relative_to(PKG).with_suffix("")
    parts = list(rel.parts)
    if parts[-1] == "__init__":
        parts = parts[:-1]
    return ".".join(parts)


def _imports(path: Path, mod: str) -> set[str]:
    """The ``hybrid_qp`` modules ``path`` imports, as dotted names below ``hybrid_qp``."""
    tree = ast.parse(path.read_text(encoding="utf-8"))
    pkg = mod if path.name == "__init__.py" else mod.rpartition(".")[0]
    out: set[str] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            names = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = pkg.split(".") if pkg else []
                base = base[:len(base) - (node.level - 1)] if node.level > 1 else base
                target = ".".join([*base, node.module] if node.module else base)
                names = [f"hybrid_qp.{target}" if target else "hybrid_qp"]
            else:
                names = [node.module or ""]
            # `from hybrid_qp.sim import plant` imports the submodule hybrid_qp.sim.plant
            names += [f"{names[0]}.{a.name}" for a in node.names
                      if (PKG / Path(*names[0].split(".")[1:]) / a.name).exists()
                      or (PKG / Path(*names[0].split(".")[1:]) / f"{a.name}.py").exists()]
        else:
            continue
        for name in names:
            if name == "hybrid_qp" or name.startswith("hybrid_qp."):
                out.add(name[len("hybrid_qp."):] if name != "hybrid_qp" else "")
    return out


def _owner(mod: str, layer: dict[str, int]) -> str | None:
    """The longest layers-block entry that is ``mod`` or a package containing it."""
    best = None
    for key in layer:
        if (mod == key or mod.startswith(key + ".")) and (best is None or len(key) > len(best)):
            best = key
    return best


MODULES = sorted(PKG.rglob("*.py"))


def test_every_module_has_a_layer() -> None:
    layer, _ = _layers()
    missing = [_module_name(p) for p in MODULES
               if _module_name(p) and _owner(_module_name(p), layer) is None]
    assert not missing, f"modules without a layer in docs/architecture.md: {missing}"


@pytest.mark.parametrize("path", MODULES, ids=lambda p: _module_name(p) or "hybrid_qp")
def test_imports_flow_downstream_only(path: Path) -> None:
    layer, never = _layers()
    mod = _module_name(path)
    if not mod:  # the root package imports only the exceptions
        assert _imports(path, mod) <= {"exceptions"}
        return
    own = layer[_owner(mod, layer)]  # type: ignore[index]
    bad = []
    for imp in sorted(_imports(path, mod)):
        key = _owner(imp, layer) if imp else None
        if key is None:
            continue  # a package's __init__ (e.g. `hybrid_qp.sim`): checked by its own file
        if layer[key] > own:
            bad.append(f"{imp} (layer {layer[key]})")
        for a, b in never:
            if (mod == a or mod.startswith(a + ".")) and (imp == b or imp.startswith(b + ".")):
                bad.append(f"{imp} (never: {a} -> {b})")
    assert not bad, f"{mod} (layer {own}) imports downstream: {bad}"


def test_the_checker_sees_a_downstream_import(tmp_path: Path) -> None:
    """The check can fail: a metrics-layer import in the model is reported."""
    layer, _ = _layers()
    f = tmp_path / "model.py"
    f.write_text("def f():\n    from hybrid_qp.metrics import compute_metrics\n")
    imps = _imports(f, "robot.model")
    assert imps == {"metrics"}
    assert layer[_owner("metrics", layer)] > layer[_owner("robot.model", layer)]  # type: ignore[index]
