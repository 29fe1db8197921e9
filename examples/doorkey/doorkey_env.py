"""MiniGrid DoorKey as a labelled env (the env protocol): pick up the key, unlock the door, reach the goal.

``make(role, batch_size, seed)`` is the factory that ``conf/env/doorkey.yaml`` names, so the
whole pipeline (collection, RPNI, the surrogate, the teacher, the student) runs on it:

    PYTHONPATH=examples/doorkey python experiments/train.py --config-dir examples/doorkey/conf \\
        env=doorkey algo=qlearning

The gymnasium side is MiniGrid's ``MiniGrid-DoorKey-5x5-v0`` under three wrappers, registered
here as :data:`GYM_ID`:

* every episode is the layout of ``reset(seed=LAYOUT_SEED)`` (MiniGrid draws the wall, door, key
  and start anew on each reset): with one layout, :func:`position` below is the env's whole
  state, so a table over it (and the surrogate's counts over it) describes the env;
* the actions are MiniGrid's left, right, forward, pickup and toggle: ``drop`` is left out
  (a key dropped on another cell would put the key's cell in the state) and so is ``done``
  (a no-op in DoorKey);
* the observation is the full grid encoding (``FullyObsWrapper``/``ImgObsWrapper``: object
  type, colour, state per cell, ``[W, H, 3]``) flattened, a float vector of 75 after
  :func:`~torchrl_automaton.envs.gym_labelled_env`'s cast.

:func:`~torchrl_automaton.envs.gym_labelled_env` adds the protocol's keys: ``label`` (events
``key``/``door``/``goal``, read off the grid by :func:`progress`), ``success`` (MiniGrid pays a
positive reward only on reaching the goal) and ``position`` (:func:`position`, 400 indices).

Run as a script, it plays random episodes in the product MDP (``AutomatonTransform`` over the
task DFA) and prints how far they got:

    python examples/doorkey/doorkey_env.py [--episodes 20] [--seed 0]
"""

from __future__ import annotations

import argparse
from collections import Counter

import gymnasium
import torch

from torchrl_automaton.automata import DFA
from torchrl_automaton.envs import LabelledGymEnv, gym_labelled_env

ALPHABET = ("none", "key", "door", "goal")
STAGES = ("start", "has key", "door unlocked", "at goal")  # the task DFA's states 0..3, as progress() reads them
SIZE = 5
LAYOUT_SEED = 0
TIME_LIMIT = 10 * SIZE * SIZE  # MiniGrid's own max_steps for DoorKey
GYM_ID = f"doorkey_example/DoorKeyFixed-{SIZE}x{SIZE}-v0"
ACTIONS = (0, 1, 2, 3, 5)  # MiniGrid's left, right, forward, pickup, toggle
# minigrid.core.constants.OBJECT_TO_IDX / STATE_TO_IDX
KEY, DOOR, GOAL, AGENT = 5, 4, 8, 10
OPEN, LOCKED = 0, 2
NUM_POSITIONS = SIZE * SIZE * 4 * 4  # cell × direction × key/door stage


def task_dfa() -> DFA:
    """key → door → goal, accepting at the goal. Another order cannot happen (the door needs the
    key, the goal is behind the door), so nothing is fatal; a repeated event changes nothing."""
    return DFA.from_transitions(4, ALPHABET, {(0, 1): 1, (1, 2): 2, (2, 3): 3}, accepting=[3])


def _grid(observation: torch.Tensor) -> torch.Tensor:
    """The flat observation ``[..., 75]`` as the grid encoding ``[..., W, H, 3]``."""
    return observation.reshape(*observation.shape[:-1], SIZE, SIZE, 3).long()


def _door(kind: torch.Tensor, state: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """``(unlocked, open)`` of the door. The agent is drawn over the cell it stands on, so a door
    missing from the grid is the open door that the agent stands in."""
    door = kind == DOOR
    hidden = ~door.flatten(-2).any(-1)
    unlocked = (door & (state != LOCKED)).flatten(-2).any(-1) | hidden
    return unlocked, (door & (state == OPEN)).flatten(-2).any(-1) | hidden


def progress(grid: torch.Tensor) -> torch.Tensor:
    """Task progress of a grid encoding ``[..., W, H, 3]`` as a symbol index ``[...]``.

    A carried key and a reached goal are recognised by their absence from the grid (the agent
    is drawn over the goal it stands on); the door counts once unlocked, open or closed again,
    so closing it does not undo progress.
    """
    kind, state = grid[..., 0], grid[..., 2]
    unlocked, _ = _door(kind, state)
    has_key = ~(kind == KEY).flatten(-2).any(-1)
    at_goal = ~(kind == GOAL).flatten(-2).any(-1)
    return torch.where(at_goal, 3, torch.where(unlocked, 2, torch.where(has_key, 1, 0)))


def position(observation: torch.Tensor) -> torch.Tensor:
    """The env's state as an index in ``[0, NUM_POSITIONS)``: the agent's cell (``y·W + x``) and
    direction, and the stage of key and door (0 key on the floor, 1 key carried, 2 door open, 3
    door closed again; the door is locked in stages 0 and 1)."""
    grid = _grid(observation)
    kind, state = grid[..., 0], grid[..., 2]
    agent = (kind == AGENT).flatten(-2).long().argmax(-1)  # x·H + y in the [W, H] encoding
    x, y = agent // SIZE, agent % SIZE
    direction = state.flatten(-2).gather(-1, agent.unsqueeze(-1)).squeeze(-1)
    unlocked, open_ = _door(kind, state)
    has_key = ~(kind == KEY).flatten(-2).any(-1)
    stage = torch.where(unlocked, torch.where(open_, 2, 3), has_key.long())
    return ((y * SIZE + x) * 4 + direction) * 4 + stage


class _Fixed(gymnasium.Wrapper):
    """One layout (``reset(seed=LAYOUT_SEED)`` every time) and the :data:`ACTIONS` subset."""

    def __init__(self, env: gymnasium.Env) -> None:
        super().__init__(env)
        self.action_space = gymnasium.spaces.Discrete(len(ACTIONS))

    def reset(self, *, seed=None, options=None):
        # the episode's seed is ignored: the layout is the randomness of DoorKey, and it is fixed
        return self.env.reset(seed=LAYOUT_SEED, options=options)

    def step(self, action):
        return self.env.step(ACTIONS[int(action)])


def _make_gym(max_steps: int = TIME_LIMIT, **kwargs) -> gymnasium.Env:
    import minigrid  # noqa: F401  (registers the MiniGrid ids)
    from gymnasium.wrappers import FlattenObservation
    from minigrid.wrappers import FullyObsWrapper, ImgObsWrapper

    env = gymnasium.make(f"MiniGrid-DoorKey-{SIZE}x{SIZE}-v0", max_steps=max_steps, **kwargs)
    return _Fixed(FlattenObservation(ImgObsWrapper(FullyObsWrapper(env))))


if GYM_ID not in gymnasium.registry:
    gymnasium.register(GYM_ID, entry_point=_make_gym)


def make(role: str, batch_size, seed: int | None, time_limit: int = TIME_LIMIT) -> LabelledGymEnv:
    """The factory: ``batch_size`` DoorKey envs side by side as a labelled env.

    DoorKey has no small teacher map: ``role`` must be ``"student"`` (the surrogate teacher is
    built from student data, ``env.surrogate_source=student_abstracted``). ``time_limit`` is
    MiniGrid's ``max_steps`` (``env.time_limit`` in the config).
    """
    if role != "student":
        raise ValueError(f"DoorKey builds only the student env (no teacher map), got role={role!r}")
    return gym_labelled_env(GYM_ID, alphabet=ALPHABET, label=lambda obs: progress(_grid(obs)),
                            success=lambda reward: reward > 0, position=position, num_positions=NUM_POSITIONS,
                            time_limit=time_limit, task_dfa=task_dfa(), batch_size=batch_size, seed=seed,
                            max_steps=time_limit)


def main() -> None:
    from torchrl.envs import Compose, TransformedEnv

    from torchrl_automaton.transforms import AutomatonTransform, ProductReward

    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--episodes", type=int, default=20)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    torch.set_num_threads(1)
    torch.manual_seed(args.seed)
    env = TransformedEnv(make("student", batch_size=1, seed=args.seed),
                         Compose(AutomatonTransform(task_dfa()), ProductReward(task_dfa(), gamma=0.99)))
    reached: Counter = Counter()
    for _ in range(args.episodes):
        episode = env.rollout(TIME_LIMIT)  # one episode: the rollout stops when it is done
        reached[STAGES[int(episode["next", "automaton_state"].max())]] += 1
    print(f"{args.episodes} random episodes on DoorKey-{SIZE}x{SIZE} (layout {LAYOUT_SEED}), furthest progress: "
          f"{dict(reached)}")

if __name__ == "__main__":
    main()
