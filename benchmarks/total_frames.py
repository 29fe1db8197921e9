"""Every env frame a method spends before its student first reaches 90% greedy success.

    python benchmarks/total_frames.py [--envs dungeon_quest officeworld ...] [--seeds 0 1 2 3 4]
                                      [--methods rounds crm_true ...] [--out outputs/total_frames]
                                      [--algo dqn --frames 61440]
                                      [--table docs/results/total_frames/table.md [--merge]]

Each method runs through the pipeline (``pipeline.run_seeds``, tabular Q-learning students, or
``--algo``'s, every method evaluated every 2,048 student frames, so that no method's first 90% is
found later only because it is looked at less often) into ``--out/<env>/<method>/seed<N>/``
(``--out/<env>/<algo>/<method>/...`` for another algo, whose rows the table names
``<env> (<algo>)``); a rerun skips the runs already done (``skip_done``). ``--frames`` sets the
student's budget (``env.frames.<algo>``). The figure per run is ``summary.json``'s
``student.env_frames_to_90``: the offline dataset's frames plus the student's frames to its
first evaluation at ≥ 90% (a run that never gets there counts its whole budget, a lower
bound). The methods:

* ``rounds``: ``loop=rounds`` (100 offline episodes, then the bidirectional loop);
* ``rounds_25``: the same from 25 offline episodes;
* ``rounds_edsm``, ``rounds_sat``, ``rounds_sat_25``: the same with evidence-driven state merging
  or the smallest consistent DFA (``automaton.learner=edsm|sat``) as the learner;
* ``jirp``: ``loop=rounds distill=false baseline=crm dataset.episodes=0``: no offline data and no
  teacher; Q-learning with CRM on the current hypothesis DFA (at first the one-state DFA that
  accepts nothing), re-learned by RPNI from the counterexamples of its own episodes: JIRP's
  loop (Xu et al. 2020, with QRM's counterfactual updates);
* ``crm_true``: CRM handed the true automaton (``dfa_source=ground_truth baseline=crm
  distill=false``): no offline data, the best any automaton learner can hope for;
* ``once_<N>``: the one-shot pipeline (``transfer=lifted``) at ``dataset.episodes=N``, with RPNI;
  ``once_sat_<N>`` the same with the smallest consistent DFA.

Every method names its learner, so that a change of the default learner changes no row.

The table (IQM over seeds with a 95% percentile-bootstrap interval, ``experiments/report.py``'s)
goes to ``--table``, with each method's ratio to ``crm_true`` and to ``once_2000``.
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
from report import bootstrap_ci, iqm  # noqa: E402
from result_table import write_table  # noqa: E402

from torchrl_automaton.pipeline import compose, run_seeds  # noqa: E402

ENVS = ("dungeon_quest", "officeworld", "building_bridge", "blind_craftsman")
METHODS = {
    "rounds": ["loop=rounds", "automaton.learner=rpni"],
    "rounds_25": ["loop=rounds", "dataset.episodes=25", "automaton.learner=rpni"],
    "rounds_edsm": ["loop=rounds", "automaton.learner=edsm"],
    "rounds_sat": ["loop=rounds", "automaton.learner=sat"],
    "rounds_sat_25": ["loop=rounds", "dataset.episodes=25", "automaton.learner=sat"],
    "jirp": ["loop=rounds", "distill=false", "baseline=crm", "dataset.episodes=0", "automaton.learner=rpni"],
    "crm_true": ["dfa_source=ground_truth", "baseline=crm", "distill=false"],
    **{f"once_{n}": [f"dataset.episodes={n}", "automaton.learner=rpni"] for n in (100, 250, 500, 1000, 2000)},
    **{f"once_sat_{n}": [f"dataset.episodes={n}", "automaton.learner=sat"] for n in (100, 250)},
}
COMMON = ["algo.eval_every=2048", "progress=false", "logger=none", "skip_done=true"]


def run_method(env: str, method: str, seeds: list[int], out: Path, algo: str = "qlearning",
               frames: int | None = None) -> list[dict]:
    budget = [f"env.frames.{algo}={frames}"] if frames else []
    overrides = [f"env={env}", f"algo={algo}", *COMMON, *budget, *METHODS[method],
                 f"seeds=[{','.join(map(str, seeds))}]"]
    where = out / env / method if algo == "qlearning" else out / env / algo / method
    return run_seeds(compose(overrides), where, env_group=env, overrides=overrides)


def row(summary: dict) -> dict:
    student, frames = summary["student"], summary["frames"]
    reached = student["env_frames_to_90"]
    return {"total": reached if reached is not None else frames["total"], "reached": reached is not None,
            "offline": frames["before_student"],
            "student": student["frames_to_90"] if reached is not None else frames["student"],
            "final": student["success_rate"], "rounds": summary.get("rounds")}


def table(results: dict[str, dict[str, list[dict]]]) -> str:
    lines = ["| env | method | seeds | total env frames to 90% (IQM, 95% CI) | offline | student | reached | "
             "× CRM (true DFA) | × one-shot 2,000 | relearns / final DFA right on feasible |",
             "|---|---|---:|---|---:|---:|---:|---:|---:|---|"]
    for env, methods in results.items():
        centre = {m: iqm(np.array([r["total"] for r in rows], dtype=float)) for m, rows in methods.items()}
        for method, rows in methods.items():
            total = np.array([r["total"] for r in rows], dtype=float)
            c, low, high = bootstrap_ci([total])
            ratio = lambda base: f"{c / centre[base]:.2f}" if base in centre else "—"  # noqa: E731
            loops = [r["rounds"] for r in rows if r["rounds"]]
            relearn = (f"{np.median([r['relearns'] for r in loops]):.0f} / "
                       f"{sum(bool(r['equivalent_on_feasible']) for r in loops)}/{len(loops)}" if loops else "—")
            lines.append(f"| {env} | {method} | {len(rows)} | {c / 1e3:.1f}k [{low / 1e3:.1f}k, {high / 1e3:.1f}k] "
                         f"| {np.median([r['offline'] for r in rows]) / 1e3:.1f}k "
                         f"| {np.median([r['student'] for r in rows]) / 1e3:.1f}k "
                         f"| {sum(r['reached'] for r in rows)}/{len(rows)} | {ratio('crm_true')} "
                         f"| {ratio('once_2000')} | {relearn} |")
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--envs", nargs="+", default=list(ENVS), choices=ENVS)
    parser.add_argument("--methods", nargs="+", default=list(METHODS), choices=list(METHODS))
    parser.add_argument("--seeds", nargs="+", type=int, default=[0, 1, 2, 3, 4])
    parser.add_argument("--algo", default="qlearning", choices=("qlearning", "dqn"))
    parser.add_argument("--frames", type=int, default=None, help="each student's frames (default: env.frames.<algo>)")
    parser.add_argument("--out", type=Path, default=Path("outputs/total_frames"))
    parser.add_argument("--table", type=Path, default=None, help="write the markdown table here")
    parser.add_argument("--merge", action="store_true",
                        help="start from --table's .json: keep its rows of the methods not run now")
    args = parser.parse_args(argv)
    if args.merge and args.table is None:
        parser.error("--merge needs --table (the table whose .json it starts from)")
    torch.set_num_threads(1)
    results: dict[str, dict[str, list[dict]]] = {}
    if args.merge and args.table.with_suffix(".json").exists():
        results = json.loads(args.table.with_suffix(".json").read_text())
    for env in args.envs:
        for method in args.methods:
            summaries = run_method(env, method, args.seeds, args.out, args.algo, args.frames)
            name = env if args.algo == "qlearning" else f"{env} ({args.algo})"
            results.setdefault(name, {})[method] = [row(s) for s in summaries]
            print(f"{name} {method}: " + ", ".join(f"{r['total']:,}{'' if r['reached'] else ' (never)'}"
                                                    for r in results[name][method]), flush=True)
    text = table(results)
    print(text)
    if args.table is not None:
        write_table(args.table, text, results)


if __name__ == "__main__":
    main()
