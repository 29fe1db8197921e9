"""FrozenLake with a non-Markovian task: visit the flag (top-right cell) *before* the goal.

The task is a DFA over symbols that a LabelingTransform reads off GymEnv's observation;
AutomatonTransform adds the automaton state ω and ProductReward the product reward (paper Eq. 4).
FrozenLake's own reward (1 at the goal, whatever the path) stays available as ``env_reward``.

    python examples/frozenlake_automaton.py [--episodes 200] [--seed 0]

prints the outcome of a scripted path through the flag, of the direct path, and of random
episodes (automaton verdict vs FrozenLake's reward), then checks that relabelling the stored
random episodes offline reproduces what the online transform wrote.
"""

from __future__ import annotations

import argparse
from collections import Counter

import torch
from torchrl.envs import Compose, GymEnv, TransformedEnv

from torchrl_automaton.automata import DFA
from torchrl_automaton.transforms import AutomatonTransform, LabelingTransform, ProductReward

ALPHABET = ("none", "flag", "goal", "hole")
# The 4x4 map: S F F F / F H F H / F F F H / H F F G; the flag is cell 3 (top right).
CELL_SYMBOL = torch.zeros(16, dtype=torch.long)
CELL_SYMBOL[3], CELL_SYMBOL[15], CELL_SYMBOL[[5, 7, 11, 12]] = 1, 2, 3
LEFT, DOWN, RIGHT, UP = torch.eye(4, dtype=torch.long)
THROUGH_FLAG = [RIGHT] * 3 + [LEFT] + [DOWN] * 3 + [RIGHT]
DIRECT = [DOWN, DOWN, RIGHT, DOWN, RIGHT, RIGHT]


def task_dfa() -> DFA:
    """flag → goal accepts; the goal without the flag, or any hole, is a failure."""
    return DFA.from_transitions(4, ALPHABET, {(0, 1): 1, (1, 2): 2, (0, 2): 3, (0, 3): 3, (1, 3): 3},
                                accepting=[2], dead=[3])


def label_cells(observation: torch.Tensor) -> torch.Tensor:
    """GymEnv one-hot encodes FrozenLake's Discrete(16) observation; the cell is its argmax."""
    return CELL_SYMBOL[observation.argmax(-1)]


def task_transforms(gamma: float = 0.95) -> Compose:
    """ω (and the task's termination), then the product reward."""
    return Compose(AutomatonTransform(task_dfa()), ProductReward(task_dfa(), gamma))


def make_env(gamma: float = 0.95, is_slippery: bool = False) -> TransformedEnv:
    return TransformedEnv(GymEnv("FrozenLake-v1", is_slippery=is_slippery), Compose(
        LabelingTransform(label_cells, ALPHABET, events=True), task_transforms(gamma)))


def verdict(episode) -> str:
    dfa = task_dfa()
    final = int(episode["next", "automaton_state"][-1])
    return "accept" if dfa.accepting[final] else "dead" if dfa.dead[final] else "unfinished"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--episodes", type=int, default=200)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    torch.set_num_threads(1)
    torch.manual_seed(args.seed)
    env = make_env()
    env.set_seed(args.seed)
    for name, actions in (("through the flag", THROUGH_FLAG), ("direct to the goal", DIRECT)):
        episode = env.rollout(len(actions), actions=actions)
        print(f"{name:20s} labels {[ALPHABET[s] for s in episode['next', 'label'].tolist()]}\n"
              f"{'':20s} automaton: {verdict(episode)}, product return "
              f"{episode['next', 'reward'].sum():.2f}, FrozenLake return {episode['next', 'env_reward'].sum():.0f}")
    outcomes: Counter = Counter()
    episodes = []
    for _ in range(args.episodes):
        episode = env.rollout(100)
        episodes.append(episode)
        outcomes[(verdict(episode), int(episode["next", "env_reward"].sum()))] += 1
    print(f"{args.episodes} random episodes, (automaton verdict, FrozenLake return): {dict(outcomes)}")
    # Offline: strip what the transform wrote, relabel, compare.
    relabel = task_transforms()
    same = True
    for episode in episodes:
        stored = episode.exclude("automaton_state", ("next", "automaton_state"), ("next", "reward"))
        stored["next", "reward"] = stored["next"].pop("env_reward")
        out = relabel(stored)
        same &= bool((out["next", "automaton_state"] == episode["next", "automaton_state"]).all()
                     and (out["next", "reward"] == episode["next", "reward"]).all())
    print(f"offline relabelling reproduces the online automaton states and rewards: {same}")


if __name__ == "__main__":
    main()
