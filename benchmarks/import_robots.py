"""Write the robots imported from example-robot-data: hybrid_qp/robot/robots/<robot>.toml.

Each description is ``hybrid-qp import-urdf`` of one URDF of the PyPI package
``example-robot-data`` with the mapping ``hybrid_qp/robot/robots/import/<robot>.mapping.toml``
(see hybrid_qp/robot/urdf_import.py). ``tests/test_urdf_import.py`` checks that the shipped
files are what this script writes. Re-run after changing the importer or a mapping
(``--check`` exits 1 when a file is stale, and writes nothing).

Usage::

    pip install example-robot-data   # or: pip install -e '.[bench]'
    python benchmarks/import_robots.py [--check] [ROBOT ...]
"""

from __future__ import annotations

import argparse
import importlib.metadata
import sys
from pathlib import Path

from hybrid_qp.atomic import write_text_atomic
from hybrid_qp.robot.urdf_import import description_toml, import_urdf, load_mapping

ROBOTS_DIR = Path(__file__).resolve().parents[1] / "hybrid_qp" / "robot" / "robots"
MAPPINGS = ROBOTS_DIR / "import"
#: robot -> its URDF below example-robot-data's robots/ folder
SOURCES = {
    "centauro": "centauro_description/urdf/centauro.urdf",
    "anymal": "anymal_b_simple_description/robots/anymal.urdf",
    "solo12": "solo_description/robots/solo12.urdf",
}


def robots_root() -> Path:
    """example-robot-data's robots/ folder (SystemExit when the package is missing)."""
    try:
        dist = importlib.metadata.distribution("example-robot-data")
    except importlib.metadata.PackageNotFoundError:
        raise SystemExit("example-robot-data is not installed: pip install "
                         "example-robot-data") from None
    return Path(str(dist.locate_file("cmeel.prefix/share/example-robot-data/robots")))


def generated_text(robot: str, root: Path) -> str:
    """The description TOML of ``robot`` as this script writes it."""
    mapping_path = MAPPINGS / f"{robot}.mapping.toml"
    result = import_urdf(root / SOURCES[robot], load_mapping(mapping_path))
    header = (f"{robot}: imported from example-robot-data's {SOURCES[robot]}\n"
              f"with the mapping hybrid_qp/robot/robots/import/{mapping_path.name}.\n"
              "Do not edit: edit the mapping and run python benchmarks/import_robots.py")
    return description_toml(result.data, header)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("robots", nargs="*", help="robots (default: all): " + ", ".join(SOURCES))
    p.add_argument("--check", action="store_true", help="exit 1 if a file is stale")
    a = p.parse_args(argv)
    unknown = [r for r in a.robots if r not in SOURCES]
    if unknown:
        p.error(f"unknown robot(s) {', '.join(unknown)}; robots: {', '.join(SOURCES)}")
    root = robots_root()
    stale = []
    for robot in a.robots or list(SOURCES):
        text = generated_text(robot, root)
        out = ROBOTS_DIR / f"{robot}.toml"
        if out.exists() and out.read_text(encoding="utf-8") == text:
            continue
        stale.append(out)
        if not a.check:
            write_text_atomic(out, text)
            print(f"wrote {out}")
    if a.check and stale:
        print("stale: " + ", ".join(map(str, stale)), file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
