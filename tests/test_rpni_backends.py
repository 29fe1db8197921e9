"""RPNI's two merge loops, pure Python and numba-compiled, learn byte-identical DFAs.

The other RPNI tests run the default backend (numba where it is installed); these compare the
two on the same samples, so that both are held to the same properties.
"""

from __future__ import annotations

import importlib
import random

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from torchrl_automaton.automata import Output, rpni
from torchrl_automaton.automata.samples import random_dfa, random_strings

N, A, D = int(Output.NEUTRAL), int(Output.ACCEPT), int(Output.DEAD)
rpni_module = importlib.import_module("torchrl_automaton.automata.rpni")


def _both(samples, **kwargs):
    pytest.importorskip("numba")
    return rpni(samples, **kwargs, backend="python").to_json(), rpni(samples, **kwargs, backend="numba").to_json()


@settings(max_examples=60, deadline=None)
@given(st.sampled_from([2, 3, 6]), st.data())
def test_backends_agree_on_arbitrary_consistent_samples(alphabet_size, data):
    # Every prefix gets one drawn output: merges succeed and fail in every pattern.
    sequences = data.draw(st.lists(st.lists(st.integers(0, alphabet_size - 1), max_size=9), min_size=1, max_size=12))
    outputs: dict[tuple[int, ...], int] = {}
    samples = []
    for seq in sequences:
        labels = [outputs.setdefault(tuple(seq[:i]), data.draw(st.sampled_from([N, N, A, D])))
                  for i in range(len(seq) + 1)]
        samples.append((seq, labels))
    python, compiled = _both(samples, alphabet_size=alphabet_size)
    assert python == compiled


@settings(max_examples=25, deadline=None)
@given(st.integers(2, 24), st.sampled_from([2, 8]), st.integers(0, 10**6), st.integers(1, 400))
def test_backends_agree_on_whole_string_labels(num_states, alphabet_size, seed, count):
    target = random_dfa(num_states, alphabet_size, seed, dead_fraction=0.0, accept_fraction=0.5)
    samples = [(seq, labels[-1] == A) for seq, labels in random_strings(target, count, max_length=10, seed=seed)]
    python, compiled = _both(samples, alphabet_size=alphabet_size)
    assert python == compiled


@pytest.mark.parametrize("seed", [0, 1])
def test_backends_agree_on_raw_rl_like_traces(seed):
    # Random walks that mostly emit symbol 0, every prefix labelled: the raw traces of the
    # benchmark, where the merges are deepest (hundreds of red states).
    rng = random.Random(seed)
    target = random_dfa(6, 4, seed)
    episodes = []
    for _ in range(150):
        seq = [rng.randrange(1, 4) if rng.random() < 0.15 else 0 for _ in range(rng.randint(5, 60))]
        episodes.append((seq, target.output([seq[:i] for i in range(len(seq) + 1)]).tolist()))
    python, compiled = _both(episodes, alphabet_size=4)
    assert python == compiled
    assert rpni_module.PrefixTree(episodes, 4).num_nodes > 2000  # long zero chains: thousands of folds


def test_backend_is_validated(monkeypatch):
    with pytest.raises(ValueError, match="backend must be one of"):
        rpni([([1], True)], backend="cuda")
    monkeypatch.setattr(rpni_module, "numba", None)
    with pytest.raises(ValueError, match="needs numba"):
        rpni([([1], True)], backend="numba")
    # auto falls back to the pure-Python loop
    assert rpni([([1], True), ([], False)], backend="auto").num_states == 2
