"""Command-line interface: ``hybrid-qp <command>``.

Every failure is one line on stderr: a :class:`~hybrid_qp.exceptions.HybridQPError` (bad
input, a refused output path), an operating-system error (with the path) or running out of
memory exit with status 2; Ctrl-C exits 130 and SIGTERM 143, a running simulation recording
``interrupted``. ``--debug`` shows the traceback instead.
"""

from __future__ import annotations

import argparse
import importlib
import signal
import sys
import threading
from collections.abc import Callable, Sequence

from hybrid_qp.exceptions import HybridQPError

__all__ = ["main"]


def _cmd_summary(a: argparse.Namespace) -> int:
    from hybrid_qp.robot import KinematicsModel, load_description

    print(KinematicsModel(load_description(a.robot)).summary())
    return 0


#: command -> (module, function): each command's module is imported only when it runs
_LAZY: dict[str, tuple[str, str]] = {
    "equations": ("hybrid_qp.robot.symbolic", "cli_equations"),
    "urdf": ("hybrid_qp.robot.urdf", "cli_urdf"),
    "import-urdf": ("hybrid_qp.robot.urdf_import", "cli_import_urdf"),
    "mjcf": ("hybrid_qp.sim.mujoco.mjcf", "cli_mjcf"),
    "analyze": ("hybrid_qp.partition", "cli_analyze"),
    "run": ("hybrid_qp.experiment", "cli_run"),
    "bench": ("hybrid_qp.bench", "cli_bench"),
    "export-qps": ("hybrid_qp.qp_export", "cli_export"),
    "plots": ("hybrid_qp.report.plots", "cli_plots"),
    "animate": ("hybrid_qp.report.animate", "cli_animate"),
}


def _lazy(command: str) -> Callable[[argparse.Namespace], int]:
    module, name = _LAZY[command]

    def call(a: argparse.Namespace) -> int:
        return int(getattr(importlib.import_module(module), name)(a))

    return call


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="hybrid-qp", description=__doc__.splitlines()[0])
    p.add_argument("--debug", action="store_true", help="show tracebacks")
    sub = p.add_subparsers(dest="command", required=True)
    cmds: dict[str, Callable[[argparse.Namespace], int]] = {}

    s = sub.add_parser("summary", help="print the kinematic summary of a robot")
    s.add_argument("--robot", default="silo4", help="shipped robot name or TOML path")
    cmds["summary"] = _cmd_summary

    s = sub.add_parser("equations", help="show the symbolic T_B_Ei, F_i, G_i of a leg (CasADi)")
    s.add_argument("--robot", default="silo4")
    s.add_argument("--leg", default="1", help="leg name or 1-based index")
    s.add_argument("--codegen", metavar="DIR", help="also write generated C code to DIR")
    s.add_argument("--force", action="store_true",
                   help="replace generated code files written earlier (never other files)")
    cmds["equations"] = _lazy("equations")

    s = sub.add_parser("urdf", help="export a robot description as URDF")
    s.add_argument("--robot", default="silo4")
    s.add_argument("--out", required=True, help="output .urdf file")
    s.add_argument("--force", action="store_true",
                   help="replace an existing URDF written by hybrid-qp (never another file)")
    cmds["urdf"] = _lazy("urdf")

    s = sub.add_parser("import-urdf", help="import a URDF as a robot description (D-H rows)")
    s.add_argument("file", help="the URDF file")
    s.add_argument("--out", required=True, help="output description .toml")
    s.add_argument("--mapping", default=None,
                   help="mapping TOML: limbs (end links), wheels, locked joints, q0 / SRDF")
    s.add_argument("--force", action="store_true",
                   help="replace a description written by import-urdf (never another file)")
    cmds["import-urdf"] = _lazy("import-urdf")

    s = sub.add_parser("mjcf", help="export a robot description as MuJoCo MJCF (flat ground)")
    s.add_argument("--robot", default="silo4")
    s.add_argument("--out", required=True, help="output .xml file")
    s.add_argument("--force", action="store_true",
                   help="replace an existing MJCF written by hybrid-qp (never another file)")
    cmds["mjcf"] = _lazy("mjcf")

    s = sub.add_parser("analyze", help="rank / null-space analysis of every mode's partition")
    s.add_argument("--robot", default="silo4")
    s.add_argument("--partitions", default=None,
                   help="partition TOML (default: the robot's shipped partitions)")
    cmds["analyze"] = _lazy("analyze")

    s = sub.add_parser("run", help="run one scenario with one formulation")
    s.add_argument("--scenario", default="paper_circle", help="scenario name or TOML path")
    s.add_argument("--formulation", default="paper_pinv", help="formulation name or TOML path")
    s.add_argument("--out", default=None,
                   help="run directory (default runs/<scenario>-<formulation>); must be new, "
                        "or an earlier run with --force")
    s.add_argument("--force", action="store_true",
                   help="replace an existing run directory of hybrid-qp (never other files)")
    s.add_argument("--duration", type=float, default=None,
                   help="override the scenario duration [s]")
    s.add_argument("--no-progress", action="store_true")
    cmds["run"] = _lazy("run")

    s = sub.add_parser("bench", help="run a scenario x formulation matrix (resumable)")
    s.add_argument("config", help="bench TOML file, or a shipped bench name (bench_short, ...)")
    s.add_argument("--out", default=None, help="results directory (default from the config)")
    s.add_argument("--jobs", type=int, default=None)
    s.add_argument("--engine", choices=("pool", "ray"), default="pool",
                   help="where the runs go: local worker processes (default) or Ray tasks")
    s.add_argument("--address", default=None,
                   help="with --engine ray: the Ray cluster to join (default: start a local "
                        "one of --jobs CPUs)")
    s.add_argument("--no-progress", action="store_true")
    cmds["bench"] = _lazy("bench")

    s = sub.add_parser("export-qps", help="save every QP of a run as qpsolvers .npz files")
    s.add_argument("--scenario", default="short_bump")
    s.add_argument("--formulation", default="qp_qpsolvers_daqp")
    s.add_argument("--out", required=True)
    s.add_argument("--duration", type=float, default=None)
    s.add_argument("--every", type=int, default=1)
    s.add_argument("--force", action="store_true",
                   help="replace an earlier export in --out (never other files)")
    s.add_argument("--no-progress", action="store_true")
    cmds["export-qps"] = _lazy("export-qps")

    s = sub.add_parser("plots", help="the paper's figures for one or more run directories")
    s.add_argument("runs", nargs="+")
    s.add_argument("--out", required=True, help="output directory for PNGs")
    s.add_argument("--force", action="store_true",
                   help="replace figures hybrid_qp wrote earlier in --out (never other files)")
    cmds["plots"] = _lazy("plots")

    s = sub.add_parser("animate", help="animate a run directory")
    s.add_argument("run")
    s.add_argument("--out", default=None, help="output file (.gif or .html)")
    s.add_argument("--fps", type=int, default=10)
    s.add_argument("--max-frames", type=int, default=200)
    s.add_argument("--force", action="store_true",
                   help="replace an animation hybrid_qp wrote earlier at --out (never other "
                        "files)")
    cmds["animate"] = _lazy("animate")
    p.set_defaults(_cmds=cmds)
    return p


class Terminated(KeyboardInterrupt):
    """SIGTERM, delivered as an interruption so that a run records ``interrupted``."""


def _on_sigterm(signum: int, frame: object) -> None:
    raise Terminated()


def _failure_line(exc: BaseException) -> str:
    """The one line that says what failed: the project's message, or the OS error with its
    path(s), or what running out of memory means here."""
    if isinstance(exc, HybridQPError):
        return str(exc)
    if isinstance(exc, MemoryError):
        return "out of memory (an input asks for more than this machine has)"
    assert isinstance(exc, OSError)
    what = exc.strerror or type(exc).__name__
    paths = [p for p in (exc.filename, exc.filename2) if p is not None]
    return f"{what}: " + " -> ".join(map(str, paths)) if paths else f"{what}: {exc}"


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    previous = None
    if threading.current_thread() is threading.main_thread():
        previous = signal.signal(signal.SIGTERM, _on_sigterm)
    try:
        return int(args._cmds[args.command](args) or 0)
    except Terminated:
        print(f"hybrid-qp {args.command}: terminated", file=sys.stderr)
        return 143
    except KeyboardInterrupt:
        print(f"hybrid-qp {args.command}: interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:  # e.g. `hybrid-qp equations | head`
        import os

        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 0
    except (HybridQPError, OSError, MemoryError) as exc:
        if args.debug:
            raise
        print(f"hybrid-qp {args.command}: error: {_failure_line(exc)}", file=sys.stderr)
        return 2
    finally:
        if previous is not None:
            signal.signal(signal.SIGTERM, previous)


if __name__ == "__main__":
    sys.exit(main())
