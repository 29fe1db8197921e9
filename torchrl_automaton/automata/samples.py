"""Random automata and labelled samples, for testing and benchmarking learners."""

from __future__ import annotations

import random
from collections import deque

from torchrl_automaton.automata.dfa import DFA

__all__ = ["random_dfa", "label_prefixes", "characteristic_sample", "random_strings"]


def random_dfa(num_states: int, alphabet_size: int, seed: int, dead_fraction: float = 0.2,
               accept_fraction: float = 0.4) -> DFA:
    """A minimized random DFA (uniform successors, random outputs) from a fixed seed.

    Example:
        >>> from torchrl_automaton.automata.samples import random_dfa
        >>> random_dfa(8, 2, seed=0) == random_dfa(8, 2, seed=0)
        True
    """
    if num_states < 1 or alphabet_size < 1:
        raise ValueError(f"num_states and alphabet_size must be positive, got {num_states}, {alphabet_size}")
    rng = random.Random(seed)
    delta = [[rng.randrange(num_states) for _ in range(alphabet_size)] for _ in range(num_states)]
    draws = [rng.random() for _ in range(num_states)]
    accepting = [d < accept_fraction for d in draws]
    dead = [accept_fraction <= d < accept_fraction + dead_fraction for d in draws]
    return DFA(delta, accepting, dead).minimize()


def label_prefixes(dfa: DFA, seq: list[int]) -> list[int]:
    """The target's output after every prefix of ``seq``, empty prefix first."""
    rows, outputs = dfa.delta.tolist(), dfa.outputs.tolist()
    state, labels = 0, [outputs[0]]
    for symbol in seq:
        state = rows[state][symbol]
        labels.append(outputs[state])
    return labels


def _access_strings(dfa: DFA) -> list[list[int]]:
    rows = dfa.delta.tolist()
    access = {0: []}
    queue = deque([0])
    while queue:
        q = queue.popleft()
        for symbol, target in enumerate(rows[q]):
            if target not in access:
                access[target] = access[q] + [symbol]
                queue.append(target)
    return [access[q] for q in sorted(access)]


def _separator(dfa: DFA, p: int, q: int) -> list[int]:
    rows, outputs = dfa.delta.tolist(), dfa.outputs.tolist()
    parent = {(p, q): None}
    queue = deque([(p, q)])
    while queue:
        pair = queue.popleft()
        if outputs[pair[0]] != outputs[pair[1]]:
            suffix = []
            while parent[pair] is not None:
                pair, symbol = parent[pair]
                suffix.append(symbol)
            return suffix[::-1]
        for symbol in range(dfa.alphabet_size):
            succ = (rows[pair[0]][symbol], rows[pair[1]][symbol])
            if succ not in parent:
                parent[succ] = (pair, symbol)
                queue.append(succ)
    raise ValueError(f"states {p} and {q} are equivalent: minimize the DFA first")


def characteristic_sample(dfa: DFA) -> list[tuple[list[int], list[int]]]:
    """A characteristic sample for RPNI with per-prefix labels (de la Higuera, 2010, §12).

    Short prefixes ``Sp`` (shortlex access strings), kernel ``K = Sp ∪ Sp·Σ``, and for every
    ``u ∈ Sp``, ``v ∈ K`` reaching different states, ``u·w`` and ``v·w`` with ``w`` their
    shortest separating suffix. ``dfa`` must be minimal.
    """
    rows = dfa.delta.tolist()
    short = _access_strings(dfa)
    if len(short) != dfa.num_states:
        raise ValueError("dfa has unreachable states: minimize it first")
    kernel = [[]] + [u + [a] for u in short for a in range(dfa.alphabet_size)]
    state_of = {}
    for word in kernel + short:
        state = 0
        for symbol in word:
            state = rows[state][symbol]
        state_of[tuple(word)] = state
    words = {tuple(w) for w in kernel}
    for u in short:
        for v in kernel:
            p, q = state_of[tuple(u)], state_of[tuple(v)]
            if p != q:
                w = _separator(dfa, p, q)
                words.add(tuple(u + w))
                words.add(tuple(v + w))
    return [(list(w), label_prefixes(dfa, list(w))) for w in sorted(words, key=lambda w: (len(w), w))]


def random_strings(dfa: DFA, count: int, max_length: int, seed: int) -> list[tuple[list[int], list[int]]]:
    """``count`` uniform random strings of length ``0..max_length`` with per-prefix labels."""
    rng = random.Random(seed)
    out = []
    for _ in range(count):
        seq = [rng.randrange(dfa.alphabet_size) for _ in range(rng.randint(0, max_length))]
        out.append((seq, label_prefixes(dfa, seq)))
    return out
