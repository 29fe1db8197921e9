"""Which collection explorer makes RPNI recover the task: subgoal, novelty or uniform data.

    python benchmarks/explorers.py [--seeds 5] [--episodes 2000]

For each grid domain's student env and seed, ``collect_dataset`` with the default behaviour
(``BehaviourConfig``: 75% explorer episodes at ε = 0.3, the rest uniform) and ``explorer=``
``subgoal`` (the built-in one, which reads the true kernel), ``novelty`` (the count-based one any
env with a discrete ``position`` gets, ``NoveltyExplorer``) or none at all (uniform random:
``explorer_fraction=0``); then RPNI on the traces. Columns: the seeds whose learned DFA is
equivalent to the true task DFA, the mean number of successful episodes (what RPNI needs to see
the task end), and the mean number of distinct label sequences (traces without symbol 0). The
anchor is the subgoal explorer's row.
"""

from __future__ import annotations

import argparse
import platform

import torch

torch.set_num_threads(1)

from torchrl_automaton.automata import EpisodeEnd, rpni  # noqa: E402
from torchrl_automaton.data import BehaviourConfig, collect_dataset  # noqa: E402
from torchrl_automaton.envs import make_env  # noqa: E402

GRIDS = ("dungeon_quest", "officeworld", "blind_craftsman", "building_bridge")
BEHAVIOURS = {"subgoal": (BehaviourConfig(), "subgoal"), "novelty": (BehaviourConfig(), "novelty"),
              "uniform": (BehaviourConfig(explorer_fraction=0.0), "auto")}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--seeds", type=int, default=5)
    parser.add_argument("--episodes", type=int, default=2000)
    parser.add_argument("--envs", nargs="+", default=list(GRIDS), choices=GRIDS)
    args = parser.parse_args()
    print(f"{platform.machine()}, {args.episodes} episodes, seeds 0–{args.seeds - 1}\n")
    print("| env | explorer | true DFA recovered | successful episodes (mean) | distinct traces (mean) |")
    print("|---|---|---:|---:|---:|")
    for env in args.envs:
        truth = make_env(env).task_dfa()
        for name, (behaviour, explorer) in BEHAVIOURS.items():
            recovered, successes, distinct = 0, [], []
            for seed in range(args.seeds):
                data = collect_dataset(env, num_episodes=args.episodes, behaviour=behaviour, explorer=explorer,
                                       seed=seed)
                traces = data.traces()
                dfa = rpni(traces, alphabet_size=len(data.alphabet), alphabet=data.alphabet)
                recovered += dfa.equivalent(truth) is None
                successes.append(int((data.episodes["end"] == int(EpisodeEnd.SUCCESS)).sum()))
                distinct.append(len({tuple(sequence) for sequence, _ in traces}))
            print(f"| {env} | {name} | {recovered}/{args.seeds} | {sum(successes) / len(successes):.1f} | "
                  f"{sum(distinct) / len(distinct):.1f} |", flush=True)


if __name__ == "__main__":
    main()
