"""Does a deep student keep the start the teacher gave it? Stability of fine-tuning, per method.

    python benchmarks/hold_prior.py [--envs officeworld ...] [--algo dqn] [--seeds 0 1 ... 9]
                                    [--methods default transfer_lr ...] [--frames N]
                                    [--eval-every N] [--out outputs/hold_prior] [--from-runs]
                                    [--table docs/results/hold_prior/table.md]

Every method runs the pipeline (``pipeline.run_seeds``) on the same collected dataset size, seed
for seed, into ``--out/<env>/<algo>/<method>/seed<N>/`` (a rerun skips the runs already done).
``--frames`` cuts each student's budget (``env.frames.<algo>``) for a quick probe and
``--eval-every`` evaluates more often; the table says which budget it read. ``--from-runs``
trains nothing and tabulates the runs already under ``--out``. Per method it reports, over seeds:

* ``holds``: seeds at ≥ 90% at *every* evaluation after the first and ≥ 90% from the random starts at
  the end (``env.eval_random_starts``) — the issue's "every seed holds";
* the share of evaluations after the first at ≥ 90% (IQM) and the lowest success after the first
  (the worst seed's);
* final success from the map's start (seeds at ≥ 90%) and from the random starts (IQM);
* student frames to the first 90% and the normalised AUC of success over student frames (IQM,
  95% bootstrap CI).

The methods (``METHODS``): ``default`` (today's: ``transfer=lifted``, the teacher's table fitted
into the Q-network, fine-tuned at ``transfer_lr=5e-5`` with Adam's ε ``transfer_adam_eps=1e-3``
and half of each replay batch from the offline dataset, ``transfer_offline_ratio=0.5``);
``plain`` (the same start fine-tuned as DQN learns from scratch: ``algo.lr``, ε 1e-8, its own
replay only — the default before issue 34); ``no_adam_eps`` (the default at ε 1e-8);
``transfer_lr`` (the lower lr alone); ``rlpd_start`` (the offline half alone); the
offline-to-online baseline ``rlpd`` (no teacher: RLPD's symmetric sampling of the same dataset
from scratch, ``distill=false algo.offline_ratio=0.5``, Ball et al. 2023); the offline-to-online
baseline ``dqfd`` (Hester et al. 2018: the dataset's successful episodes as demonstrations, half
of each batch, with the large-margin loss at margin 0.8, after 10,000 pre-training updates on
them alone; 1-step TD, no prioritized replay); ``scratch`` (no teacher, no offline replay: the
automaton student alone); ``lr_1e-4``, ``lr_3e-5`` (the default fine-tuned at that lr,
``transfer_lr``: for TD3 and DDPG, whose default fine-tunes at ``algo.lr``); ``policy_delay_16``
(TD3's actor updated once per 16 critic updates, not 2: the critic adapts before the actor
follows its gradient).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np
import torch

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "experiments"))
from report import bootstrap_ci  # noqa: E402
from result_table import write_table  # noqa: E402

from torchrl_automaton.pipeline import compose, run_seeds  # noqa: E402

ENVS = ("officeworld", "dungeon_quest", "building_bridge", "blind_craftsman", "dungeon_quest_continuous")
METHODS = {
    "default": [],
    "plain": ["transfer_lr=null", "transfer_offline_ratio=null", "transfer_adam_eps=null"],
    "no_adam_eps": ["transfer_adam_eps=null"],
    "transfer_lr": ["transfer_offline_ratio=null", "transfer_adam_eps=null"],
    "rlpd_start": ["transfer_lr=null", "transfer_adam_eps=null"],
    "rlpd": ["distill=false", "algo.offline_ratio=0.5"],
    "dqfd": ["distill=false", "algo.offline_ratio=0.5", "algo.offline_episodes=successful", "algo.demo_margin=0.8",
             "algo.pretrain_updates=10000"],
    "scratch": ["distill=false"],
    # a lower fine-tuning lr for the actor-critic students (their transfer_lr is null: algo.lr)
    "lr_1e-4": ["transfer_lr=1.0e-4"],
    "lr_3e-5": ["transfer_lr=3.0e-5"],
    # TD3's actor updated 8× less often than its critic (algo.policy_delay 2 → 16)
    "policy_delay_16": ["algo.policy_delay=16"],
    # the actor held near its start (the teacher's moves): ‖π(s) − π_0(s)‖², weight 1 → 0 over 100k frames
    "anchor": ["algo.actor_anchor=1.0", "algo.actor_anchor_frames=100000"],
}
COMMON = ["progress=false", "logger=none", "skip_done=true"]


def run_method(env: str, algo: str, method: str, seeds: list[int], frames: int | None, eval_every: int | None,
               out: Path) -> list[dict]:
    budget = [f"env.frames.{algo}={frames}"] if frames else []
    budget += [f"algo.eval_every={eval_every}"] if eval_every else []
    overrides = [f"env={env}", f"algo={algo}", *COMMON, *budget, *METHODS[method],
                 f"seeds=[{','.join(map(str, seeds))}]"]
    return run_seeds(compose(overrides), out / env / algo / method, env_group=env, overrides=overrides)


def row(summary: dict) -> dict:
    student = summary["student"]
    share, lowest = student["share_at_90_after_first"], student["min_success_after_first"]
    anywhere = student.get("random_start_success_rate")
    return {"share": share, "lowest": lowest, "final": student["success_rate"], "anywhere": anywhere,
            "holds": share == 1.0 and (anywhere is None or anywhere >= 0.9),
            "frames_to_90": student["frames_to_90"], "auc": student["success_auc"], "frames": student["frames"]}


def _iqm_ci(values: list[float], scale: float = 1.0, digits: int = 2) -> str:
    c, low, high = bootstrap_ci([np.array(values, dtype=float)])
    return f"{c / scale:.{digits}f} [{low / scale:.{digits}f}, {high / scale:.{digits}f}]"


def table(results: dict[str, dict[str, list[dict]]]) -> str:
    lines = ["| env | method | seeds | holds | share ≥ 90% after the first (IQM) | lowest after the first | "
             "final ≥ 90% | final from random starts (IQM) | student frames to 90% (IQM, k) | AUC (IQM) | "
             "budget |", "|---|---|---:|---:|---|---:|---:|---|---|---|---:|"]
    for env, methods in results.items():
        for method, rows in methods.items():
            reached = [r["frames_to_90"] for r in rows if r["frames_to_90"] is not None]
            anywhere = [r["anywhere"] for r in rows if r["anywhere"] is not None]
            lines.append(
                f"| {env} | {method} | {len(rows)} | {sum(r['holds'] for r in rows)}/{len(rows)} "
                f"| {_iqm_ci([r['share'] for r in rows])} | {min(r['lowest'] for r in rows):.0%} "
                f"| {sum(r['final'] >= 0.9 for r in rows)}/{len(rows)} "
                f"| {_iqm_ci(anywhere) if anywhere else '—'} "
                f"| {(_iqm_ci(reached, 1e3, 1) + f', {len(reached)}/{len(rows)} reach') if reached else 'never'} "
                f"| {_iqm_ci([r['auc'] for r in rows])} | {int(np.median([r['frames'] for r in rows])):,} |")
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--envs", nargs="+", default=["officeworld"], choices=ENVS)
    parser.add_argument("--algo", default="dqn", choices=("dqn", "td3", "ddpg"))
    parser.add_argument("--methods", nargs="+", default=list(METHODS), choices=list(METHODS))
    parser.add_argument("--seeds", nargs="+", type=int, default=list(range(10)))
    parser.add_argument("--frames", type=int, default=None, help="each student's frames (default: env.frames.<algo>)")
    parser.add_argument("--eval-every", type=int, default=None, help="student frames between evaluations "
                        "(default: algo.eval_every, 5%% of the budget)")
    parser.add_argument("--out", type=Path, default=Path("outputs/hold_prior"))
    parser.add_argument("--table", type=Path, default=None, help="write the markdown table here (and its .json)")
    parser.add_argument("--from-runs", action="store_true",
                        help="train nothing: read the summary.json of runs already under --out")
    args = parser.parse_args(argv)
    torch.set_num_threads(1)
    results: dict[str, dict[str, list[dict]]] = {}
    for env in args.envs:
        for method in args.methods:
            summaries = ([json.loads((args.out / env / args.algo / method / f"seed{s}" / "summary.json").read_text())
                          for s in args.seeds] if args.from_runs else
                         run_method(env, args.algo, method, args.seeds, args.frames, args.eval_every, args.out))
            rows = [row(s) for s in summaries]
            results.setdefault(env, {})[method] = rows
            print(f"{env} {method}: holds {sum(r['holds'] for r in rows)}/{len(rows)}, lowest "
                  f"{[r['lowest'] for r in rows]}", flush=True)
    text = table(results)
    print(text)
    if args.table is not None:
        write_table(args.table, text, results)


if __name__ == "__main__":
    main()
