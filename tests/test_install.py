"""The wheel: built from a copy of the checkout, it holds every shipped file and the code.

The wheel is built by pip (``pip wheel --no-deps``, an isolated build with the setuptools
that ``pyproject.toml`` asks for) from a copy of the files a build reads, so that the build
leaves nothing in the checkout. Installing the wheel and running it from outside the clone
is ``.ci/run``'s job.
"""

from __future__ import annotations

import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
DATA = "hybrid_qp/_shipped"


def _repo_files(pattern: str) -> set[str]:
    """Files of the checkout matching ``pattern``, relative to the repo, as POSIX strings."""
    return {p.relative_to(REPO).as_posix() for p in REPO.glob(pattern) if p.is_file()}


@pytest.fixture(scope="module")
def wheel_names(tmp_path_factory) -> set[str]:
    """The file names inside a wheel built from a copy of the checkout."""
    tmp = tmp_path_factory.mktemp("wheel")
    src = tmp / "src"
    src.mkdir()
    shutil.copy2(REPO / "pyproject.toml", src)
    shutil.copy2(REPO / "README.md", src)
    shutil.copytree(REPO / "hybrid_qp", src / "hybrid_qp", symlinks=True,
                    ignore=shutil.ignore_patterns("__pycache__"))
    shutil.copytree(REPO / "formulations", src / "formulations")
    shutil.copytree(REPO / "benchmarks" / "scenarios", src / "benchmarks" / "scenarios")
    for bench in (REPO / "benchmarks").glob("bench_*.toml"):
        shutil.copy2(bench, src / "benchmarks")
    res = subprocess.run([sys.executable, "-m", "pip", "wheel", "--quiet", "--no-deps",
                          "--wheel-dir", str(tmp / "dist"), str(src)],
                         capture_output=True, text=True, timeout=300, check=False)
    assert res.returncode == 0, res.stderr[-3000:]
    (wheel,) = (tmp / "dist").glob("hybrid_qp-*.whl")
    with zipfile.ZipFile(wheel) as zf:
        return set(zf.namelist())


def test_every_shipped_data_file_is_in_the_wheel(wheel_names):
    expected = ({f"{DATA}/{n}" for n in _repo_files("formulations/*.toml")}
                | {f"{DATA}/{n}" for n in _repo_files("benchmarks/bench_*.toml")}
                | {f"{DATA}/{n}" for n in _repo_files("benchmarks/scenarios/**/*")}
                | _repo_files("hybrid_qp/robot/robots/*.toml"))
    assert f"{DATA}/benchmarks/scenarios/short_bump.toml" in expected
    assert f"{DATA}/benchmarks/scenarios/faults/fault_imu_noise.toml" in expected
    assert "hybrid_qp/robot/robots/silo4.partitions.toml" in expected
    assert expected - wheel_names == set()


def test_the_wheel_holds_the_package_code_and_no_other(wheel_names):
    code = _repo_files("hybrid_qp/**/*.py")
    assert "hybrid_qp/shipped.py" in code
    assert {n for n in wheel_names if n.endswith(".py")} == code
