"""Plant-step benchmark: ``Plant.step`` replayed on the recorded steps of closed-loop runs.

Records, from a run of each scenario (``--formulation``, default ``paper_pinv_generated``),
every call of the kinematic plant's step: the state it was given, the command, ``dt``,
``mode``, ``stance``, the contact model's warm starts (``Contacts.n_est``) and the step it
returned. Then replays the calls on a fresh plant (same model and terrain), ``--rounds``
times, and prints per scenario the median / mean / p90 over the steps of each step's best
time [us] (the least over the rounds), over all steps, over
the rolling and over the walking steps, and the largest difference of the replayed steps
from the recorded ones (state pose, joints, diagnostics).

``--save FILE`` pickles the recordings, ``--load FILE`` replays saved ones instead of running
the scenarios: record at one commit, replay at another (``PYTHONPATH`` pointing at each
checkout in turn) to get before/after figures on the same inputs and the largest difference
between the two implementations' steps.

Usage::

    python benchmarks/plant_step_time.py [--scenario short_bump:30 paper_circle:60]
        [--rounds 3] [--save rec.pkl | --load rec.pkl]

Figures (shared 2-core machine, recordings made at 0ace81f, best of 3 rounds per step,
median over the steps; before = 0ace81f, after = the float wheel contacts and stacked
closure Jacobians, every replayed step bit-identical): short_bump rolling 469 -> 287 us,
walking 826 -> 494 us; paper_circle (60 s) rolling 356 -> 250 us, walking 880 -> 530 us;
rover_bumps (10 s, 2 rounds) 660 -> 456 us.
"""

from __future__ import annotations

import argparse
import math
import pickle
import statistics
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

from hybrid_qp.control import load_formulation
from hybrid_qp.sim.plant import Plant, PlantStep
from hybrid_qp.sim.runner import Simulation
from hybrid_qp.sim.scenario import load_scenario

DEFAULT_SCENARIOS = ("short_bump:30", "paper_circle:60")


def record(scenario: str, duration: float, formulation: str) -> list[dict[str, Any]]:
    """Run the closed loop once and keep every ``Plant.step`` call (inputs and result)."""
    sim = Simulation(load_scenario(scenario), load_formulation(formulation))
    plant = sim.plant
    assert isinstance(plant, Plant), "a kinematic-plant scenario is needed"
    inner = plant.step
    rec: list[dict[str, Any]] = []

    def step(state, qd, dt, *, mode=None, stance=None):  # type: ignore[no-untyped-def]
        n_est = plant.contacts.n_est.copy()
        out = inner(state, qd, dt, mode=mode, stance=stance)
        rec.append(dict(state=state.copy(), qd=np.array(qd, dtype=float), dt=dt, mode=mode,
                        stance=stance, n_est=n_est, out=_summary(out)))
        return out

    plant.step = step  # type: ignore[method-assign]
    with tempfile.TemporaryDirectory(prefix="hybrid_qp_plant_step_") as scratch:
        sim.run(Path(scratch) / "run", duration=duration, progress=False)
    return rec


def _summary(ps: PlantStep) -> dict[str, Any]:
    """The numbers of a step that a replay must reproduce."""
    s = ps.state
    return dict(T=np.concatenate([s.T_world_B.translation, s.T_world_B.rotation.ravel()]),
                qj=s.qj.copy(), v_B=s.v_B.copy(),
                diag=np.array([ps.contact_residual, ps.height_error, ps.max_gap,
                               float(ps.converged), float(ps.iterations)]),
                support=s.support, lifted=ps.lifted, mode=s.mode)


def _difference(a: dict[str, Any], b: dict[str, Any]) -> float:
    """Largest absolute difference of two step summaries (inf when discrete fields differ)."""
    if a["support"] != b["support"] or a["lifted"] != b["lifted"] or a["mode"] != b["mode"]:
        return math.inf
    return max(float(np.max(np.abs(a[k] - b[k]))) for k in ("T", "qj", "v_B", "diag"))


def replay(scenario: str, rec: list[dict[str, Any]], rounds: int
           ) -> tuple[list[float], list[str], float, float]:
    """Time every recorded step ``rounds`` times on a fresh plant: per-step best times [s]
    (the least of the rounds: the machine's noise only adds),
    the step modes, the largest difference from the recording and its iteration-free part
    (the difference of the state alone)."""
    sim = Simulation(load_scenario(scenario), load_formulation("paper_pinv"))
    plant = Plant(sim.model, sim.scenario.terrain.true, sim.plant.options)
    times = np.empty((rounds, len(rec)))
    worst = worst_state = 0.0
    for k in range(rounds):
        for i, r in enumerate(rec):
            plant.contacts.n_est[:] = r["n_est"]
            t0 = time.perf_counter()
            out = plant.step(r["state"], r["qd"], r["dt"], mode=r["mode"], stance=r["stance"])
            times[k, i] = time.perf_counter() - t0
            if k == 0:
                got = _summary(out)
                worst = max(worst, _difference(got, r["out"]))
                d_state = max(float(np.max(np.abs(got[f] - r["out"][f])))
                              for f in ("T", "qj", "v_B"))
                worst_state = max(worst_state, d_state)
    modes = [r["out"]["mode"] for r in rec]
    return list(np.min(times, axis=0)), modes, worst, worst_state


def _row(label: str, t: list[float]) -> str:
    if not t:
        return f"  {label:<8} (no steps)"
    us = [x * 1e6 for x in t]
    return (f"  {label:<8} n={len(us):5d}  median {statistics.median(us):8.1f} us  "
            f"mean {statistics.fmean(us):8.1f} us  p90 {float(np.percentile(us, 90)):8.1f} us")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--scenario", nargs="+", default=list(DEFAULT_SCENARIOS),
                    help="NAME:DURATION [s] of each scenario to record")
    ap.add_argument("--formulation", default="paper_pinv_generated")
    ap.add_argument("--rounds", type=int, default=3)
    io = ap.add_mutually_exclusive_group()
    io.add_argument("--save", type=Path, help="pickle the recordings here")
    io.add_argument("--load", type=Path, help="replay these recordings")
    a = ap.parse_args(argv)
    if a.load is not None:
        recs: dict[str, list[dict[str, Any]]] = pickle.loads(a.load.read_bytes())
    else:
        recs = {}
        for spec in a.scenario:
            name, _, dur = spec.partition(":")
            recs[name] = record(name, float(dur) if dur else 30.0, a.formulation)
        if a.save is not None:
            a.save.write_bytes(pickle.dumps(recs))
    for name, rec in recs.items():
        t, modes, worst, worst_state = replay(name, rec, a.rounds)
        print(f"{name}: {len(rec)} plant steps, best of {a.rounds} rounds per step; "
              f"max difference from the recording: state {worst_state:.3g}, "
              f"with diagnostics {worst:.3g}")
        print(_row("all", t))
        for m in ("rolling", "walking"):
            print(_row(m, [x for x, mm in zip(t, modes) if mm == m]))
    return 0


if __name__ == "__main__":
    sys.exit(main())
