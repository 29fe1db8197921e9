"""Overhead of AutomatonTransform over the bare env, side by side, at batch 1024 and batch 1.

    python benchmarks/transform.py [--steps 200] [--repeats 5] [--envs]

For every batch size it times ``env.rollout(steps, break_when_any_done=False)`` (the loop
collectors run: step, step_mdp, partial reset) for the bare env, the env wrapped in an empty
``TransformedEnv`` (TorchRL's own wrapper cost), and the env with the AutomatonTransform in
two configurations. The env is a minimal batched EnvBase that emits a random label per step,
so that the env itself costs as little as possible and the transform's share is not hidden.
With ``--envs``, the project's benchmark grid envs (``torchrl_automaton.envs.make_env``) are
timed too. Reported: env steps per second (batch × steps / s), the best of ``--repeats``.
"""

from __future__ import annotations

import argparse
import time

import torch
from tensordict import TensorDict
from torchrl.data import Categorical, Composite, Unbounded
from torchrl.envs import Compose, EnvBase, TransformedEnv

from torchrl_automaton.automata import DFA
from torchrl_automaton.transforms import AutomatonTransform, ProductReward

# Episodes of the random-label env end on their own with this probability per step, so that
# partial resets happen in the timed loop as they do in training.
TERMINATION_PROBABILITY = 0.01
# As in the grid envs, most steps emit "none": an event (a uniform non-zero symbol) is rare.
EVENT_PROBABILITY = 0.05


class RandomLabelEnv(EnvBase):
    """Batched env whose step draws a random symbol (``label``, mostly 0) and a 4-d observation."""

    def __init__(self, num_symbols: int, batch_size: int, seed: int = 0) -> None:
        super().__init__(batch_size=torch.Size([batch_size]))
        shape = self.batch_size
        self.num_symbols = num_symbols
        self.generator = torch.Generator().manual_seed(seed)
        self.action_spec = Categorical(4, shape=shape, dtype=torch.long)
        self.observation_spec = Composite(
            observation=Unbounded(shape=(*shape, 4)),
            label=Categorical(num_symbols, shape=shape, dtype=torch.long), shape=shape)
        self.reward_spec = Unbounded(shape=(*shape, 1))

    def _reset(self, tensordict):
        shape = self.batch_size
        return TensorDict(observation=torch.zeros(*shape, 4), label=torch.zeros(shape, dtype=torch.long),
                          done=torch.zeros(*shape, 1, dtype=torch.bool),
                          terminated=torch.zeros(*shape, 1, dtype=torch.bool), batch_size=shape)

    def _step(self, tensordict):
        shape = self.batch_size
        terminated = torch.rand(*shape, 1, generator=self.generator) < TERMINATION_PROBABILITY
        return TensorDict(
            observation=torch.rand(*shape, 4, generator=self.generator),
            label=torch.where(torch.rand(shape, generator=self.generator) < EVENT_PROBABILITY,
                              torch.randint(1, self.num_symbols, shape, generator=self.generator), 0),
            reward=torch.zeros(*shape, 1), done=terminated.clone(), terminated=terminated, batch_size=shape)

    def _set_seed(self, seed):
        self.generator.manual_seed(seed if seed is not None else 0)


def dungeon_like_dfa() -> DFA:
    """Key → chest → shield → dragon, the dragon early is fatal (8 states, 5 symbols)."""
    alphabet = ("none", "key", "chest", "shield", "dragon")
    transitions = {(0, 1): 1, (1, 2): 2, (2, 3): 3, (3, 4): 4, (0, 4): 5, (1, 4): 5, (2, 4): 5,
                   (0, 3): 6, (6, 1): 7, (7, 2): 3, (6, 4): 5, (7, 4): 5}
    return DFA.from_transitions(8, alphabet, transitions, accepting=[4], dead=[5])


def steps_per_second(envs: dict[str, EnvBase], steps: int, repeats: int) -> dict[str, float]:
    """Best-of-``repeats`` rate of each env; the variants take turns so that load from other
    processes on the machine hits them alike."""
    best = dict.fromkeys(envs, float("inf"))
    for env in envs.values():
        env.set_seed(0)
        env.rollout(10, break_when_any_done=False)  # warm-up: specs, caches
    for _ in range(repeats):
        for name, env in envs.items():
            start = time.perf_counter()
            env.rollout(steps, break_when_any_done=False)
            best[name] = min(best[name], time.perf_counter() - start)
    return {name: env.batch_size.numel() * steps / best[name] for name, env in envs.items()}


def variants(make_bare, dfa: DFA) -> dict[str, EnvBase]:
    return {
        "bare env": make_bare(),
        "TransformedEnv, no transform": TransformedEnv(make_bare(), Compose()),
        "AutomatonTransform (ω only)": TransformedEnv(make_bare(), AutomatonTransform(dfa)),
        "AutomatonTransform (ω, one-hot) + ProductReward": TransformedEnv(
            make_bare(), Compose(AutomatonTransform(dfa, onehot=True), ProductReward(dfa, 0.99))),
    }


def report(title: str, make_bare, dfa: DFA, steps: int, repeats: int) -> None:
    rates = steps_per_second(variants(make_bare, dfa), steps, repeats)
    bare = rates["bare env"]
    print(f"\n{title}")
    print("| variant | steps/s | vs bare |")
    print("|---|---:|---:|")
    for name, rate in rates.items():
        print(f"| {name} | {rate:,.0f} | {rate / bare:.0%} |")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--steps", type=int, default=200)
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--envs", action="store_true", help="also time the project's benchmark envs")
    args = parser.parse_args()
    torch.set_num_threads(1)
    print(f"torch {torch.__version__}, {args.steps} steps, best of {args.repeats}")
    dfa = dungeon_like_dfa()
    for batch in (1024, 1):
        report(f"RandomLabelEnv, batch {batch}", lambda b=batch: RandomLabelEnv(dfa.alphabet_size, b), dfa,
               args.steps, args.repeats)
    if args.envs:
        from torchrl_automaton.envs import make_env

        for name in ("dungeon_quest", "officeworld"):
            for batch in (1024, 1):
                probe = make_env(name, role="student", batch_size=[batch])
                report(f"{name}, batch {batch}", lambda n=name, b=batch: make_env(n, role="student", batch_size=[b]),
                       probe.task_dfa(), args.steps, args.repeats)


if __name__ == "__main__":
    main()
