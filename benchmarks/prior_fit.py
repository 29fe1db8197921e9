"""Does a DQN network fitted to the teacher's lifted table act as the teacher, before any update?

    python benchmarks/prior_fit.py [--envs dungeon_quest ...] [--steps 3000 20000] [--seed 0]
                                   [--starts 64] [--out outputs/prior_fit]
                                   [--table docs/results/hold_prior/prior_fit.md]

For each grid domain and each number of Adam steps (``algo.prior_steps``) it runs the pipeline
with a DQN student of the default transfer (``transfer=lifted``) and a budget of one collection
batch made of uniform-random frames (so the network is never updated), and reports the fit's
MSE, its greedy agreement with the lifted table on the dataset's (state, ω) pairs
(``summary["q_prior"]["greedy_agreement"]``) and the greedy success from the map's start and
from ``--starts`` random starts at 0 frames. A tabular student of the same transfer starts from
the lifted table itself; its success is the row this fit should reach.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import torch
from result_table import write_table

from torchrl_automaton.pipeline import compose, run
from torchrl_automaton.pipeline.artifacts import read_csv

ENVS = ("dungeon_quest", "officeworld", "building_bridge", "blind_craftsman")


def start_of(env: str, algo: str, steps: int | None, seed: int, starts: int, out: Path) -> dict:
    """The run's q_prior figures and its greedy success at 0 frames (map start, random starts)."""
    frames = [f"env.frames.{algo}=64", f"algo.init_random_frames={64 if algo == 'dqn' else 0}"]
    fit = [f"algo.prior_steps={steps}"] if steps is not None else []
    overrides = [f"env={env}", f"algo={algo}", f"seed={seed}", f"env.eval_random_starts={starts}", "algo.eval_every=0",
                 "progress=false", "logger=none", "skip_done=true", *frames, *fit]
    summary = run(compose(overrides), out, env_group=env, overrides=overrides)
    first = read_csv(out / "student_metrics.csv")[0]
    return {"mse": summary.get("q_prior", {}).get("mse"), "agreement": summary.get("q_prior", {}).get(
        "greedy_agreement"), "success": first["success_rate"], "random_starts": first["random_start_success_rate"]}


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--envs", nargs="+", default=list(ENVS), choices=ENVS)
    parser.add_argument("--steps", nargs="+", type=int, default=[3000, 20000])
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--starts", type=int, default=64)
    parser.add_argument("--out", type=Path, default=Path("outputs/prior_fit"))
    parser.add_argument("--table", type=Path, default=None)
    args = parser.parse_args(argv)
    torch.set_num_threads(1)
    lines = [f"| env (seed {args.seed}) | start | MSE | greedy as the teacher | success at 0 frames | "
             f"from {args.starts} random starts |", "|---|---|---:|---:|---:|---:|"]
    results = {}
    for env in args.envs:
        table = start_of(env, "qlearning", None, args.seed, args.starts, args.out / env / "table")
        rows = {"lifted table (tabular student)": table}
        for steps in args.steps:
            rows[f"network, {steps:,} steps"] = start_of(env, "dqn", steps, args.seed, args.starts,
                                                         args.out / env / f"dqn_{steps}")
        results[env] = rows
        for name, r in rows.items():
            # summary.json rounds the MSE to 6 decimals
            mse = "—" if r["mse"] is None else f"{r['mse']:.1e}" if r["mse"] else "< 5e-7"
            agreement = "—" if r["agreement"] is None else f"{r['agreement']:.1%}"
            lines.append(f"| {env} | {name} | {mse} | {agreement} | {r['success']:.0%} | {r['random_starts']:.0%} |")
        print("\n".join(lines[-len(rows):]), flush=True)
    text = "\n".join(lines) + "\n"
    print(text)
    if args.table is not None:
        write_table(args.table, text, results)


if __name__ == "__main__":
    main()
