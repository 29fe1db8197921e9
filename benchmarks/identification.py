"""Identification curves: how many dataset episodes each learner needs to learn the task.

    python benchmarks/identification.py                   # 4 grid domains × 7 sizes × 10 seeds
    python benchmarks/identification.py --quick           # 2 sizes × 2 seeds, a smoke run

For every grid domain, dataset size (episodes) and seed, the offline dataset the pipeline
collects (``stages.collect`` with the default config of ``experiments/train.py`` for that env:
its behaviour policy, batch size and time limit; only ``dataset.episodes`` and ``seed`` vary)
is learned from by this project's RPNI and EDSM (``stages.learn_automaton`` with
``automaton.learner=rpni|edsm``, the same traces) and by AALpy 2.0's ``run_RPNI`` in Moore mode
(one sample per distinct labelled prefix, as ``benchmarks/rpni.py`` feeds it). A learned DFA
*identifies* the task when it agrees with the env's ``task_dfa()`` on every label sequence an
episode can emit (:func:`~torchrl_automaton.envs.feasible.feasible_counterexample`: the map's
moves from its start, within the time limit, until the task ends); plain equivalence over all
sequences (``DFA.equivalent``) is recorded beside it.

Writes ``identification.json`` (every run), ``identification.md`` (the table) and
``identification.png`` (the curves) under ``--out``. Every random choice comes from the seeds.
"""

from __future__ import annotations

import argparse
import contextlib
import io
import json
import platform
import sys
import time
from pathlib import Path

import torch
from hydra import compose, initialize_config_dir

from torchrl_automaton._atomic import savefig_atomic, write_atomic
from torchrl_automaton.automata import DFA
from torchrl_automaton.automata.rpni import numba
from torchrl_automaton.envs import make_env
from torchrl_automaton.envs.feasible import feasible_counterexample
from torchrl_automaton.pipeline import stages

sys.path.insert(0, str(Path(__file__).resolve().parent))
from rpni import aalpy_prefix_data, run_aalpy  # noqa: E402  (benchmarks/rpni.py drives AALpy)

DOMAINS = ("dungeon_quest", "blind_craftsman", "officeworld", "building_bridge")
EPISODES = (25, 50, 100, 200, 250, 500, 1000, 2000)
LEARNERS = ("rpni", "edsm", "sat", "aalpy_rpni")
#: a learner identifies a domain at the fewest episodes from which on this share of seeds does
TARGET_RATE = 0.9
CONF = Path(__file__).resolve().parents[1] / "conf"


def from_moore(model, alphabet) -> DFA:
    """AALpy's Moore machine (outputs 0/1/2 = Output) as a DFA; a missing transition is a self-loop."""
    states = list(model.states)
    states.remove(model.initial_state)
    states.insert(0, model.initial_state)
    index = {id(s): i for i, s in enumerate(states)}
    transitions = {(index[id(s)], a): index[id(t)] for s in states for a, t in s.transitions.items()}
    return DFA.from_transitions(len(states), alphabet, transitions,
                                accepting=[i for i, s in enumerate(states) if s.output == 1],
                                dead=[i for i, s in enumerate(states) if s.output == 2]).canonical()


def learn(name: str, cfg, dataset) -> DFA:
    if name == "aalpy_rpni":
        data = aalpy_prefix_data(dataset.traces(collapse_repeats=cfg.collapse_repeats))
        return from_moore(run_aalpy(data, "moore"), dataset.alphabet)
    cfg.automaton.learner = name
    return stages.learn_automaton(cfg, dataset)


def run_domain(domain: str, episodes: tuple[int, ...], seeds: int) -> list[dict]:
    with initialize_config_dir(config_dir=str(CONF), version_base="1.3"):
        cfg = compose("train", overrides=[f"env={domain}"])
    env = make_env(domain, **stages.env_kwargs(cfg))
    truth = env.task_dfa()
    rows = []
    for count in episodes:
        for seed in range(seeds):
            cfg.dataset.episodes, cfg.seed = count, seed
            with contextlib.redirect_stdout(io.StringIO()):
                dataset = stages.collect(cfg)
            for name in LEARNERS:
                start = time.perf_counter()
                dfa = learn(name, cfg, dataset)
                seconds = time.perf_counter() - start
                counterexample = feasible_counterexample(env, dfa, truth)
                rows.append({"domain": domain, "episodes": count, "seed": seed, "learner": name,
                             "states": dfa.num_states, "true_states": truth.num_states, "seconds": seconds,
                             "identified": counterexample is None, "feasible_counterexample": counterexample,
                             "equivalent": dfa.equivalent(truth) is None})
            done = {r["learner"]: r["identified"] for r in rows[-len(LEARNERS):]}
            print(f"{domain} {count} seed {seed}: {done}", flush=True)
    return rows


def rates(rows: list[dict]) -> dict:
    """``{domain: {learner: {episodes: share of seeds identified}}}``."""
    out: dict = {}
    for r in rows:
        cell = out.setdefault(r["domain"], {}).setdefault(r["learner"], {}).setdefault(r["episodes"], [])
        cell.append(r["identified"])
    return {d: {name: {e: sum(v) / len(v) for e, v in sorted(by.items())} for name, by in learners.items()}
            for d, learners in out.items()}


def smaller_bound(rows: list[dict]) -> dict:
    """``{domain: {episodes: share of seeds}}`` where no learner found a DFA with fewer states than
    the task's. Every learned DFA is consistent with its data, so elsewhere the smallest DFA
    consistent with the data is not the task's: no learner that returns one (an exact, SAT-style
    learner) identifies it either. An upper bound on such a learner's curve."""
    smaller: dict = {}
    for r in rows:
        seeds = smaller.setdefault(r["domain"], {}).setdefault(r["episodes"], {})
        seeds[r["seed"]] = seeds.get(r["seed"], False) or r["states"] < r["true_states"]
    return {d: {e: 1 - sum(v.values()) / len(v) for e, v in sorted(by.items())} for d, by in smaller.items()}


def needed(curve: dict[int, float]) -> int | None:
    """The fewest episodes from which on (every larger size too) the rate is at least TARGET_RATE."""
    best = None
    for count in sorted(curve, reverse=True):
        if curve[count] < TARGET_RATE:
            break
        best = count
    return best


def table(curves: dict, bound: dict, episodes: tuple[int, ...], seeds: int) -> str:
    lines = [f"Share of {seeds} seeds whose learned DFA identifies the task (env-feasible equivalence), "
             f"by dataset episodes; last column: the fewest episodes from which on ≥ {TARGET_RATE:.0%} do. "
             "*minimum DFA, at most*: the share of seeds where no learner found a consistent DFA smaller than "
             "the task's (a learner of the minimum consistent DFA identifies on no other seed).", "",
             "| domain | learner | " + " | ".join(str(e) for e in episodes) + f" | ≥ {TARGET_RATE:.0%} from |",
             "|---|---|" + "---|" * (len(episodes) + 1)]
    for domain, learners in curves.items():
        for name, curve in learners.items():
            at = needed(curve)
            lines.append(f"| {domain} | {name} | " + " | ".join(f"{curve[e]:.0%}" for e in episodes)
                         + f" | {at if at is not None else '> ' + str(max(episodes))} |")
        at = needed(bound[domain])
        lines.append(f"| {domain} | *minimum DFA, at most* | " + " | ".join(f"{bound[domain][e]:.0%}" for e in episodes)
                     + f" | {at if at is not None else '> ' + str(max(episodes))} |")
    return "\n".join(lines) + "\n"


STYLES = {"rpni": ("o", "-"), "edsm": ("s", "--"), "sat": ("D", "-"), "aalpy_rpni": ("^", ":")}


def figure(curves: dict, bound: dict, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, len(curves), figsize=(4 * len(curves), 3.4), squeeze=False)
    for ax, (domain, learners) in zip(axes[0], curves.items()):
        for name, curve in learners.items():
            marker, line = STYLES[name]
            ax.plot(list(curve), list(curve.values()), marker=marker, ls=line, label=name, alpha=0.85)
        ax.plot(list(bound[domain]), list(bound[domain].values()), color="black", lw=0.8, ls="-.",
                label="minimum DFA, at most")
        ax.axhline(TARGET_RATE, color="grey", lw=0.8, ls="--")
        ax.set_xscale("log")
        ax.set_title(domain)
        ax.set_xlabel("dataset episodes")
        ax.set_ylim(-0.03, 1.03)
    axes[0][0].set_ylabel("share of seeds identified")
    axes[0][-1].legend(loc="lower right")
    fig.tight_layout()
    savefig_atomic(fig, path, dpi=110)
    plt.close(fig)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--domains", nargs="+", default=list(DOMAINS), choices=DOMAINS)
    parser.add_argument("--episodes", nargs="+", type=int, default=list(EPISODES))
    parser.add_argument("--seeds", type=int, default=10)
    parser.add_argument("--quick", action="store_true", help="episodes 25 and 250, 2 seeds")
    parser.add_argument("--out", type=Path, default=Path("docs/results/identification"))
    args = parser.parse_args()
    torch.set_num_threads(1)
    episodes = (25, 250) if args.quick else tuple(args.episodes)
    seeds = 2 if args.quick else args.seeds
    if seeds < 1 or min(episodes) < 1:
        raise ValueError(f"--seeds and --episodes must be positive, got {seeds} and {episodes}")
    start = time.perf_counter()
    rows = [r for domain in args.domains for r in run_domain(domain, episodes, seeds)]
    curves, bound = rates(rows), smaller_bound(rows)
    meta = {"command": " ".join(["python", "benchmarks/identification.py", *sys.argv[1:]]),
            "machine": f"{platform.processor() or platform.machine()}, python {platform.python_version()}, "
                       f"torch {torch.__version__}, numba {getattr(numba, '__version__', 'not installed')}",
            "seconds": time.perf_counter() - start, "episodes": list(episodes), "seeds": seeds}
    needs = {d: {name: needed(curve) for name, curve in learners.items()} for d, learners in curves.items()}
    args.out.mkdir(parents=True, exist_ok=True)
    record = {"meta": meta, "rates": curves, "needed": needs, "minimum_dfa_bound": bound, "runs": rows}
    write_atomic(args.out / "identification.json", (json.dumps(record, indent=1) + "\n").encode())
    text = table(curves, bound, episodes, seeds)
    write_atomic(args.out / "identification.md", text.encode())
    figure(curves, bound, args.out / "identification.png")
    print(text)
    print(f"{meta['seconds']:.0f} s; wrote {args.out}/identification.{{json,md,png}}")


if __name__ == "__main__":
    main()
