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


def _tree_arrays(samples, alphabet_size=None, capacity=1024):
    """The compiled prefix tree of ``samples`` (None where the flat path refuses them)."""
    import numpy as np

    flat = rpni_module._flat_samples(samples, alphabet_size)
    if flat is None:
        return None
    child, output, bad = rpni_module._compiled_tree(*flat, capacity=capacity)
    if bad >= 0:
        return flat[-1], None, None, bad
    return flat[-1], child.tolist(), np.asarray(output).tolist(), bad


@settings(max_examples=80, deadline=None)
@given(st.sampled_from([None, 2, 3, 300]), st.data())
def test_compiled_prefix_tree_is_prefix_tree(alphabet_size, data):
    # The numba path builds the tree from flat arrays: the same nodes in the same order as
    # PrefixTree, the same first conflicting sample, and rpni learns the same DFA either way.
    pytest.importorskip("numba")
    high = 2 if alphabet_size is None else alphabet_size - 1
    symbol = st.integers(0, high)
    sequences = data.draw(st.lists(st.lists(symbol, max_size=8), min_size=1, max_size=10))
    whole = data.draw(st.booleans())
    labels = st.sampled_from([N, N, A, D, Output.ACCEPT, Output.NEUTRAL])
    samples = []
    for seq in sequences:
        seq = seq if data.draw(st.booleans()) else tuple(seq)
        if whole:
            label = data.draw(st.sampled_from([True, False, Output.ACCEPT, Output.DEAD, Output.NEUTRAL]))
        else:  # may conflict with an earlier sample: both builders must see it
            label = data.draw(st.lists(labels, min_size=len(seq) + 1, max_size=len(seq) + 1))
        samples.append((seq, label))
    # a small first capacity: the builder stops, the arrays grow and it resumes mid-sample
    arrays = _tree_arrays(samples, alphabet_size, capacity=data.draw(st.sampled_from([1, 2, 3, 1024])))
    assert arrays is not None
    size, child, output, bad = arrays
    try:
        tree = rpni_module.PrefixTree(samples, alphabet_size)
    except ValueError as error:
        assert bad >= 0 and f"(sample {bad})" in str(error)
        with pytest.raises(ValueError, match=f"\\(sample {bad}\\)"):
            rpni(samples, alphabet_size=alphabet_size, backend="numba")
        return
    assert bad == -1
    assert (size, child, output) == (tree.alphabet_size, tree.child, tree.output.tolist())
    python = rpni(samples, alphabet_size=alphabet_size, backend="python").to_json()
    assert rpni(samples, alphabet_size=alphabet_size, backend="numba").to_json() == python


@pytest.mark.parametrize("samples", [
    [([1, True], True)], [([1, 2], 1)], [((1, 2), [N, N, 5])], [([1, 2], [N, N])], [([1, -2], True)],
    [([1], [N, True])], [([1, 2, 3], True, 0)], [[[1], True], "ab"], [({1: 2}, True)],
    [([2 ** 70], True)], [([1, 2], (N, A, A)), ([1], True)],
])
def test_flat_path_refuses_what_it_does_not_take(samples):
    # Anything but the common case goes to PrefixTree's per-sample checks (which name the sample).
    assert _tree_arrays(samples) is None or rpni_module.PrefixTree(samples) is not None


def _plain(samples, **kwargs):
    """The pure-Python loop without witnesses: every merge decided by a full fold."""
    kept = rpni_module.WITNESSES
    rpni_module.WITNESSES = 0
    try:
        return rpni(samples, **kwargs, backend="python").to_json()
    finally:
        rpni_module.WITNESSES = kept


@settings(max_examples=60, deadline=None)
@given(st.sampled_from([2, 3, 6]), st.integers(0, 10**6), st.integers(5, 80), st.floats(0.05, 0.6))
def test_witnesses_refuse_exactly_the_merges_the_fold_refuses(alphabet_size, seed, count, event_rate):
    # Random walks of a random task with every prefix labelled: hundreds of refused merges per
    # blue node, most refuted by a witness word. Plain folding, witnesses in Python and
    # witnesses compiled must learn the same DFA.
    rng = random.Random(seed)
    target = random_dfa(rng.randint(2, 8), alphabet_size, seed)
    episodes = []
    for _ in range(count):
        seq = [rng.randrange(1, alphabet_size) if rng.random() < event_rate else 0 for _ in range(rng.randint(0, 40))]
        episodes.append((seq, target.output([seq[:i] for i in range(len(seq) + 1)]).tolist()))
    plain = _plain(episodes, alphabet_size=alphabet_size)
    python, compiled = _both(episodes, alphabet_size=alphabet_size)
    assert python == plain
    assert compiled == plain
