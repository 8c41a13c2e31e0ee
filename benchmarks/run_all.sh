#!/usr/bin/env bash
# Every command behind benchmarks/RESULTS.md, in the order they were run (from the repo root,
# with the package installed: pip install -e ".[dev,bench]").
set -euo pipefail
cd "$(dirname "$0")/.."
rm -rf benchmarks/results/paper benchmarks/results/short benchmarks/results/faults benchmarks/results/offtrack benchmarks/results/seeds benchmarks/results/tip benchmarks/results/tip_circle benchmarks/results/engines
hybrid-qp bench benchmarks/bench_paper.toml --no-progress
hybrid-qp bench benchmarks/bench_short.toml --no-progress
hybrid-qp bench benchmarks/bench_faults.toml --no-progress
hybrid-qp bench benchmarks/bench_offtrack.toml --no-progress
hybrid-qp bench benchmarks/bench_seeds.toml --no-progress
hybrid-qp bench benchmarks/bench_tip.toml --no-progress
hybrid-qp bench benchmarks/bench_tip_circle.toml --no-progress
hybrid-qp bench benchmarks/bench_engines.toml --no-progress
rm -rf benchmarks/results/qp_solvers
hybrid-qp bench benchmarks/bench_qp_solvers.toml --no-progress
python benchmarks/step_time.py --scenario short_bump --duration 20 --out benchmarks/results/step_time.json --results-md benchmarks/RESULTS.md
python benchmarks/loop_profile.py --formulation qp_direct_daqp_generated --results-md benchmarks/RESULTS.md
python benchmarks/solve_floor.py --duration 8 --results-md benchmarks/RESULTS.md
python benchmarks/bad_inputs_table.py --results-md benchmarks/RESULTS.md
hybrid-qp analyze > benchmarks/results/analyze.txt
hybrid-qp plots benchmarks/results/paper/runs/paper_circle-paper_pinv-r1 benchmarks/results/paper/runs/paper_circle-qp_qpsolvers_daqp-r1 --out benchmarks/figures --force
hybrid-qp animate benchmarks/results/short/runs/short_bump-qp_qpsolvers_daqp-r1 --out benchmarks/figures/short_bump_qp.gif --fps 8 --max-frames 48 --force
python benchmarks/paper_table.py --results-md benchmarks/RESULTS.md
hybrid-qp plots benchmarks/results/offtrack/runs/paper_circle_offtrack-paper_pinv-r1 benchmarks/results/offtrack/runs/paper_circle_offtrack-qp_qpsolvers_daqp-r1 --out benchmarks/figures/offtrack --force
python benchmarks/tip_ablation.py --bench tip --results-md benchmarks/RESULTS.md --force
python benchmarks/tip_ablation.py --bench tip_circle --results-md benchmarks/RESULTS.md --force
python benchmarks/engine_table.py --results-md benchmarks/RESULTS.md
rm -rf benchmarks/results/mujoco
hybrid-qp bench benchmarks/bench_mujoco.toml --no-progress
python benchmarks/mujoco_table.py --results-md benchmarks/RESULTS.md
python benchmarks/qpbench_set.py
python benchmarks/qpbench_run.py --results-md benchmarks/RESULTS.md
rm -rf benchmarks/results/sweep
hybrid-qp bench benchmarks/bench_sweep.toml --engine ray --no-progress
python benchmarks/sweep_table.py --results-md benchmarks/RESULTS.md
# step_time.py times PlaCo when its venv exists: bash benchmarks/placo_venv.sh (once).
# Not run here (about 2 h on 2 cores): the tip-over ablation on five seed terrains,
#   hybrid-qp bench benchmarks/bench_tip_seeds.toml --no-progress
#   python benchmarks/tip_ablation.py --bench tip_seeds --results-md benchmarks/RESULTS.md --force
