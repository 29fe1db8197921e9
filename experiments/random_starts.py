"""Greedy success of a run's network student from random starts, not only from the map's start.

    python experiments/random_starts.py RUN_DIR [RUN_DIR ...] [--starts 100] [--seed 7]

The evaluation of ``train.py`` starts every episode at the map's start, where the policy and the
env are deterministic: one path decides it. This rolls the run's ``student.pt`` out greedily from
``--starts`` start positions drawn anywhere (``make_env(..., random_start=True)``, in the DFA's
initial state) and prints, per run, the share of episodes that succeed within the env's time
limit. ``docs/training.md`` ("TD3: an actor that executes the teacher") uses it on the priors
(a run with ``algo.total_frames`` below ``algo.init_random_frames`` saves its student before any
update) and on the trained students.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import torch

from torchrl_automaton.automata import DFA
from torchrl_automaton.envs import make_env
from torchrl_automaton.pipeline.artifacts import Student
from torchrl_automaton.trainers import algorithm, build_agent, evaluate, make_agent_env


def random_start_success(run: Path, starts: int = 100, seed: int = 7) -> float:
    """The share of ``starts`` greedy episodes from random starts that succeed."""
    summary = json.loads((run / "summary.json").read_text())
    config = summary["config"]
    student = Student.load(run)
    spec = algorithm(student.config["algo"])
    if spec.tabular:
        raise ValueError(f"{run}: a tabular student is a table over positions; this script rolls out networks")
    fields = set(spec.config.__dataclass_fields__)
    cfg = spec.config(**{k: v for k, v in student.config.items() if k in fields})
    # only the ω input matters for a greedy rollout, so no product reward and no advice
    dfa = DFA.load(run / "dfa.json") if config["baseline"] in ("automaton", "crm") else None
    limit = config["env"].get("time_limit")  # the run's, as train.py gives it (env_kwargs)
    base = make_env(config["env"]["name"], batch_size=[starts], seed=seed, random_start=True,
                    **({} if limit is None else {"time_limit": limit}))
    env = make_agent_env(base, cfg, dfa, product_reward=False) if dfa is not None else make_agent_env(base, cfg)
    torch.manual_seed(seed)
    agent = build_agent(env, cfg)
    # a transfer=paper student's loss has the Q_avg blend's value estimator, which acting never reads
    missing = [k for k in agent.loss.load_state_dict(student.loss, strict=False).missing_keys
               if not k.startswith("_value_estimator.")]
    if missing:
        raise ValueError(f"{run / 'student.pt'} lacks {missing[:4]}: not a student of this algorithm's networks")
    return evaluate(env, agent.policy)["success_rate"]  # one greedy episode per row, to the time limit


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("runs", nargs="+", type=Path, help="run directories of train.py")
    parser.add_argument("--starts", type=int, default=100, help="episodes, each from its own random start")
    parser.add_argument("--seed", type=int, default=7, help="the env's seed (the starts it draws)")
    args = parser.parse_args()
    if args.starts < 1:
        parser.error(f"--starts must be >= 1, got {args.starts}")
    torch.set_num_threads(1)
    for run in args.runs:
        print(f"{run}: {random_start_success(run, args.starts, args.seed):.0%} of {args.starts} random starts")


if __name__ == "__main__":
    main()
