"""The teacher stage's exact-success check (``surrogate.success_probability``) on a large model.

    python benchmarks/success_check.py            # 500 states x 6 actions, 5 symbols, horizon 200
    python benchmarks/success_check.py --states 1000 --horizon 100

A random model of ``--states`` abstract states (each action moves at most two states away and
emits a symbol 5% of the time, as a grid's counts do; ``support="observed"``, α = 0) and a
5-state chain task. It times the check as the teacher stage calls it (the greedy policy's
and the optimum's), best of ``--repeats``, beside the dense einsum recursion it replaced
(``--no-anchor`` skips that), and checks that both give the same probabilities.
"""

from __future__ import annotations

import argparse
import platform
import time

import torch

torch.set_num_threads(1)

from torchrl_automaton.automata import DFA  # noqa: E402
from torchrl_automaton.surrogate import TransitionModel, success_probability  # noqa: E402

ALPHABET = ("none", "a", "b", "c", "d")


def random_model(states: int, actions: int, transitions: int, seed: int = 0) -> TransitionModel:
    g = torch.Generator().manual_seed(seed)
    s = torch.randint(states, (transitions,), generator=g)
    nxt = (s + torch.randint(-2, 3, (transitions,), generator=g)).clamp(0, states - 1)
    labels = torch.where(torch.rand(transitions, generator=g) < 0.05,
                         torch.randint(1, len(ALPHABET), (transitions,), generator=g), 0)
    return TransitionModel.from_transitions(
        states=s, actions=torch.randint(actions, (transitions,), generator=g), next_states=nxt, labels=labels,
        starts=torch.randint(states, (300,), generator=g), num_states=states, num_actions=actions, alphabet=ALPHABET)


def dense_recursion(model: TransitionModel, dfa: DFA, horizon: int, policy: torch.Tensor | None) -> torch.Tensor:
    """The check as it was: a dense einsum per step (the anchor)."""
    joint = model.probabilities().unsqueeze(-1) * model.label_probabilities()
    successor = dfa.delta.long()
    accepting, dead = dfa.accepting[successor], dfa.dead[successor]
    p = torch.zeros(model.num_states, dfa.num_states, dtype=torch.float64)
    for _ in range(horizon):
        after = torch.where(accepting, 1.0, torch.where(dead, 0.0, p[:, successor]))
        by_action = torch.einsum("xays,yqs->xaq", joint, after)
        p = by_action.max(1).values if policy is None else by_action.gather(1, policy.unsqueeze(1)).squeeze(1)
    return p


def best_of(repeats: int, fn) -> tuple[float, torch.Tensor]:
    times, out = [], None
    for _ in range(repeats):
        start = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - start)
    return min(times), out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--states", type=int, default=500)
    parser.add_argument("--actions", type=int, default=6)
    parser.add_argument("--horizon", type=int, default=200)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--no-anchor", action="store_true")
    args = parser.parse_args()
    model = random_model(args.states, args.actions, transitions=40 * args.states)
    dfa = DFA.from_transitions(5, ALPHABET, {(0, 1): 1, (1, 2): 2, (2, 3): 3, (3, 4): 4}, accepting=[4])
    policy = torch.zeros(args.states, dfa.num_states, dtype=torch.long)
    print(f"{platform.processor() or platform.machine()}, torch {torch.__version__}, 1 thread; {model}")
    print("| check | success_probability (s) | dense einsum (s) | speed-up | max abs difference |")
    print("|---|---:|---:|---:|---:|")
    for name, pol in (("optimum", None), ("greedy policy", policy)):
        ours, p = best_of(args.repeats, lambda: success_probability(model, dfa, args.horizon, pol))
        if args.no_anchor:
            print(f"| {name} | {ours:.3f} | | | |")
            continue
        dense, q = best_of(args.repeats, lambda: dense_recursion(model, dfa, args.horizon, pol))
        print(f"| {name} | {ours:.3f} | {dense:.3f} | {dense / ours:.1f}x | {float((p - q).abs().max()):.1e} |")


if __name__ == "__main__":
    main()
