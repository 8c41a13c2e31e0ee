"""Command-line interface: ``hybrid-qp <command>``.

Every command turns a :class:`~hybrid_qp.exceptions.HybridQPError` into one clear line on
stderr and exit status 2; ``--debug`` shows the traceback instead.
"""

from __future__ import annotations

import argparse
import importlib
import sys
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
    cmds["equations"] = _lazy("equations")

    s = sub.add_parser("urdf", help="export a robot description as URDF")
    s.add_argument("--robot", default="silo4")
    s.add_argument("--out", required=True, help="output .urdf file")
    cmds["urdf"] = _lazy("urdf")

    s = sub.add_parser("analyze", help="rank / null-space analysis of every mode's partition")
    s.add_argument("--robot", default="silo4")
    s.add_argument("--partitions", default=None,
                   help="partition TOML (default: the robot's shipped partitions)")
    cmds["analyze"] = _lazy("analyze")

    s = sub.add_parser("run", help="run one scenario with one formulation")
    s.add_argument("--scenario", default="paper_circle", help="scenario name or TOML path")
    s.add_argument("--formulation", default="paper_pinv", help="formulation name or TOML path")
    s.add_argument("--out", default=None,
                   help="run directory (default runs/<scenario>-<formulation>)")
    s.add_argument("--duration", type=float, default=None,
                   help="override the scenario duration [s]")
    s.add_argument("--no-progress", action="store_true")
    cmds["run"] = _lazy("run")

    s = sub.add_parser("bench", help="run a scenario x formulation matrix (resumable)")
    s.add_argument("config", help="bench TOML file")
    s.add_argument("--out", default=None, help="results directory (default from the config)")
    s.add_argument("--jobs", type=int, default=None)
    s.add_argument("--no-progress", action="store_true")
    cmds["bench"] = _lazy("bench")

    s = sub.add_parser("export-qps", help="save every QP of a run as qpsolvers .npz files")
    s.add_argument("--scenario", default="short_bump")
    s.add_argument("--formulation", default="qp_qpsolvers_daqp")
    s.add_argument("--out", required=True)
    s.add_argument("--duration", type=float, default=None)
    s.add_argument("--every", type=int, default=1)
    s.add_argument("--no-progress", action="store_true")
    cmds["export-qps"] = _lazy("export-qps")

    s = sub.add_parser("plots", help="the paper's figures for one or more run directories")
    s.add_argument("runs", nargs="+")
    s.add_argument("--out", required=True, help="output directory for PNGs")
    cmds["plots"] = _lazy("plots")

    s = sub.add_parser("animate", help="animate a run directory")
    s.add_argument("run")
    s.add_argument("--out", default=None, help="output file (.gif or .html)")
    s.add_argument("--fps", type=int, default=10)
    s.add_argument("--max-frames", type=int, default=200)
    cmds["animate"] = _lazy("animate")
    p.set_defaults(_cmds=cmds)
    return p


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args._cmds[args.command](args) or 0)
    except HybridQPError as exc:
        if args.debug:
            raise
        print(f"hybrid-qp {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"hybrid-qp {args.command}: interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:  # e.g. `hybrid-qp equations | head`
        import os

        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 0


if __name__ == "__main__":
    sys.exit(main())
