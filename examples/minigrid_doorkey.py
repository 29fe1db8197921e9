"""MiniGrid DoorKey as a product MDP: pick up the key, open the door, reach the goal.

MiniGrid is wrapped for TorchRL with ``GymWrapper`` (its observation goes through MiniGrid's
``FullyObsWrapper``/``ImgObsWrapper`` first, so the observation is the full grid encoding,
``"pixels"`` ``uint8 [W, H, 3]``: object type, colour, state per cell). A LabelingTransform
reads task progress off that grid, in event mode: it emits ``key``/``door``/``goal`` on the step
that achieves each, and AutomatonTransform runs the task DFA with the product reward.

    pip install minigrid
    python examples/minigrid_doorkey.py [--size 5] [--episodes 20] [--seed 0]
"""

from __future__ import annotations

import argparse
from collections import Counter

import torch
from torchrl.envs import Compose, GymWrapper, TransformedEnv

from torchrl_automaton.automata import DFA
from torchrl_automaton.transforms import AutomatonTransform, LabelingTransform, ProductReward

ALPHABET = ("none", "key", "door", "goal")
STAGES = ("start", "has key", "door open", "at goal")  # the names of the DFA's states 0..3
# minigrid.core.constants.OBJECT_TO_IDX / STATE_TO_IDX
KEY, DOOR, GOAL, OPEN = 5, 4, 8, 0


def task_dfa() -> DFA:
    """key → door → goal; other orders cannot happen in DoorKey, so nothing is fatal."""
    return DFA.from_transitions(4, ALPHABET, {(0, 1): 1, (1, 2): 2, (2, 3): 3}, accepting=[3])


def progress(grid: torch.Tensor) -> torch.Tensor:
    """Task progress of a full-grid encoding ``[..., W, H, 3]`` as a symbol index ``[...]``.

    The agent is drawn over the cell it stands on, so a carried key, an open door that the agent
    stands in and a reached goal are all recognised by their absence from the grid.
    """
    kind, state = grid[..., 0], grid[..., 2]

    def visible(obj: int) -> torch.Tensor:
        return (kind == obj).flatten(-2).any(-1)

    door_open = ((kind == DOOR) & (state == OPEN)).flatten(-2).any(-1) | ~visible(DOOR)
    return torch.where(~visible(GOAL), 3, torch.where(door_open, 2, torch.where(~visible(KEY), 1, 0)))


def make_env(size: int = 5, gamma: float = 0.99) -> TransformedEnv:
    import gymnasium as gym
    import minigrid  # noqa: F401  (registers the MiniGrid ids)
    from minigrid.wrappers import FullyObsWrapper, ImgObsWrapper

    base = GymWrapper(ImgObsWrapper(FullyObsWrapper(gym.make(f"MiniGrid-DoorKey-{size}x{size}-v0"))))
    return TransformedEnv(base, Compose(
        LabelingTransform(progress, ALPHABET, in_keys=["pixels"], events=True),
        AutomatonTransform(task_dfa()), ProductReward(task_dfa(), gamma)))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--size", type=int, default=5)
    parser.add_argument("--episodes", type=int, default=20)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    torch.set_num_threads(1)
    torch.manual_seed(args.seed)
    env = make_env(args.size)
    env.set_seed(args.seed)
    reached: Counter = Counter()
    for _ in range(args.episodes):
        episode = env.rollout(1000)  # MiniGrid truncates DoorKey episodes itself
        reached[STAGES[int(episode["next", "automaton_state"].max())]] += 1
    print(f"{args.episodes} random episodes on DoorKey-{args.size}x{args.size}, furthest progress: "
          f"{dict(reached)}")


if __name__ == "__main__":
    main()
