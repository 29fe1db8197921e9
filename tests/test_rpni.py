import copy
import os
import random
import subprocess
import sys
import tracemalloc

import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st

from torchrl_automaton.automata import DFA, Output, PrefixTree, rpni
from torchrl_automaton.automata.samples import characteristic_sample, label_prefixes, random_dfa, random_strings

N, A, D = int(Output.NEUTRAL), int(Output.ACCEPT), int(Output.DEAD)


@settings(max_examples=40, deadline=None)
@given(st.integers(2, 16), st.sampled_from([2, 3, 8]), st.integers(0, 10**6), st.integers(1, 120),
       st.booleans())
def test_result_reproduces_every_labelled_prefix(num_states, alphabet_size, seed, count, whole_labels):
    target = random_dfa(num_states, alphabet_size, seed)
    samples = random_strings(target, count, max_length=10, seed=seed)
    if whole_labels:  # only the last prefix labelled, as a bool or an Output
        samples = [(seq, Output(labels[-1]) if i % 2 else labels[-1] == A)
                   for i, (seq, labels) in enumerate(samples)]
        samples = [(seq, label) for seq, label in samples
                   if not (isinstance(label, bool) and not label and target.output([seq])[0] == D)]
    dfa = rpni(samples, alphabet_size=alphabet_size)
    for seq, label in samples:
        got = label_prefixes(dfa, seq)
        if isinstance(label, bool):
            assert (got[-1] == A) == label
        elif isinstance(label, Output):
            assert got[-1] == label
        else:
            assert got == label


@pytest.mark.parametrize("alphabet_size", [2, 8])
@settings(max_examples=12, deadline=None)
@given(num_states=st.integers(8, 32), seed=st.integers(0, 10**6), extra=st.integers(0, 300))
def test_identifies_target_from_characteristic_sample_and_supersets(alphabet_size, num_states, seed, extra):
    target = random_dfa(num_states, alphabet_size, seed)
    sample = characteristic_sample(target)
    assert rpni(sample, alphabet_size=alphabet_size) == target
    superset = sample + random_strings(target, extra, max_length=12, seed=seed + 1)
    assert rpni(superset, alphabet_size=alphabet_size) == target


def _first_visits(dfa: DFA) -> list[int]:
    """States in the order a row-major scan of ``[0] + delta`` first meets them."""
    seen: list[int] = []
    for q in [0] + dfa.delta.flatten().tolist():
        if q not in seen:
            seen.append(q)
    return seen


def test_result_is_canonical_when_red_states_are_not_in_bfs_order():
    # Red-blue promotes states in the order it meets them, which here is not the BFS order of the
    # final automaton: the result must still be renumbered (and be the minimal automaton).
    samples = [([1, 0, 0, 1, 0, 1], [D, N, D, D, D, A, N])]
    dfa = rpni(samples, alphabet_size=2)
    assert _first_visits(dfa) == list(range(dfa.num_states))  # BFS numbering: new states appear in order
    assert dfa == dfa.canonical() == dfa.minimize()
    assert label_prefixes(dfa, samples[0][0]) == samples[0][1]


@settings(max_examples=60, deadline=None)
@given(st.sampled_from([2, 3]), st.data())
def test_result_is_minimal_and_canonical(alphabet_size, data):
    # Arbitrary consistent samples (every prefix gets one drawn output, whatever automaton that takes),
    # not only those of a small target: there red states are often met in BFS order anyway.
    sequences = data.draw(st.lists(st.lists(st.integers(0, alphabet_size - 1), max_size=7), min_size=1, max_size=6))
    outputs: dict[tuple[int, ...], int] = {}
    samples = []
    for seq in sequences:
        labels = [outputs.setdefault(tuple(seq[:i]), data.draw(st.sampled_from([N, A, D])))
                  for i in range(len(seq) + 1)]
        samples.append((seq, labels))
    dfa = rpni(samples, alphabet_size=alphabet_size)
    assert _first_visits(dfa) == list(range(dfa.num_states))
    assert dfa == dfa.minimize()
    for seq, labels in samples:
        assert label_prefixes(dfa, seq) == labels


def test_identification_fails_without_the_characteristic_pairs():
    """Guards the test above: a sample missing separating strings does not identify the target."""
    target = random_dfa(16, 2, seed=3)
    kernel_only = [s for s in characteristic_sample(target) if len(s[0]) <= 2]
    assert rpni(kernel_only, alphabet_size=2) != target


@settings(max_examples=25, deadline=None)
@given(st.integers(2, 12), st.sampled_from([2, 5]), st.integers(0, 10**6), st.randoms(use_true_random=False))
def test_result_is_independent_of_sample_order_and_duplicates(num_states, alphabet_size, seed, rng):
    target = random_dfa(num_states, alphabet_size, seed)
    samples = random_strings(target, 60, max_length=8, seed=seed)
    reference = rpni(samples, alphabet_size=alphabet_size).to_json()
    shuffled = samples + [rng.choice(samples) for _ in range(20)]
    rng.shuffle(shuffled)
    assert rpni(shuffled, alphabet_size=alphabet_size).to_json() == reference


def test_result_is_independent_of_hash_seed():
    script = (
        "from torchrl_automaton.automata import rpni;"
        "from torchrl_automaton.automata.samples import random_dfa, random_strings;"
        "t = random_dfa(10, 3, 5);"
        "print(rpni([(s, {0: 'n', 1: 'a', 2: 'd'}[l[-1]] == 'a') for s, l in random_strings(t, 200, 9, 1)],"
        " 3).to_json())"
    )
    # PYTHONPATH passes through: run from a worktree (or a mutation copy), the child imports that tree
    path = {"PYTHONPATH": os.environ["PYTHONPATH"]} if "PYTHONPATH" in os.environ else {}
    outputs = {subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, check=True,
                              env={"PYTHONHASHSEED": str(h), "PATH": "", **path}).stdout for h in (1, 12345)}
    assert len(outputs) == 1


def test_long_single_trace_without_recursion_and_linear_memory():
    """An RL-like episode of 10^5 steps: mostly "nothing happened", a few events, success."""
    rng = random.Random(0)
    sizes = {}
    for length in (100_000, 200_000):
        seq = [0 if rng.random() < 0.99 else rng.randrange(1, 5) for _ in range(length - 1)] + [5]
        tracemalloc.start()
        dfa = rpni([(seq, [N] * length + [A])], alphabet_size=6)
        sizes[length] = tracemalloc.get_traced_memory()[1]
        tracemalloc.stop()
        assert label_prefixes(dfa, seq) == [N] * length + [A]
    per_node = sizes[200_000] / 200_001
    assert per_node < 100, f"{per_node:.0f} bytes per prefix-tree node"
    assert sizes[200_000] < 2.4 * sizes[100_000]


def test_conflicting_labels_name_the_sequence():
    with pytest.raises(ValueError, match=r"conflicting labels for prefix \[1, 2\].*ACCEPT and DEAD"):
        rpni([([1, 2], [N, N, A]), ([1, 2, 0], [N, N, D, D])])
    with pytest.raises(ValueError, match=r"conflicting.*\[3\]"):
        rpni([([3], True), ([3], Output.DEAD)])


def test_callers_data_is_not_mutated():
    samples = [([2, 1, 1], [N, N, N, A]), ((1,), Output.DEAD), (torch.tensor([1, 2]), False)]
    frozen = copy.deepcopy(samples)
    rpni(samples, alphabet_size=3)
    assert [list(s) for s, _ in samples] == [list(s) for s, _ in frozen]
    assert [label for _, label in samples] == [label for _, label in frozen]


@pytest.mark.parametrize("samples, kwargs, error, match", [
    ([([0, 5], True)], {"alphabet_size": 3}, ValueError, r"symbols must lie in \[0, 3\)"),
    ([([0, -1], True)], {}, ValueError, "symbols must lie"),
    ([([0, 1.0], True)], {}, TypeError, "must hold ints"),
    ([("ab", True)], {}, TypeError, "list, tuple or tensor"),
    ([([0, 1], [N, N])], {}, ValueError, "2 per-prefix labels for a sequence of length 2"),
    ([([0], [N, 7])], {}, ValueError, "Output values"),
    ([([0], 1)], {}, TypeError, "label must be a bool, an Output"),
    ([[0, 1, 2]], {}, TypeError, r"\(sequence, label\) pair"),
    ([([0], True)], {"alphabet_size": 0}, ValueError, "alphabet_size must be a positive int"),
    ([([0], True)], {"alphabet_size": 1, "alphabet": ("a", "b")}, ValueError, "alphabet has 2 names"),
])
def test_bad_input_is_refused(samples, kwargs, error, match):
    with pytest.raises(error, match=match):
        rpni(samples, **kwargs)


def test_learns_the_quest_task_from_traces_and_completes_with_self_loops():
    # key → door, door before key kills; symbol 3 is never seen and becomes a self-loop
    data = [([1, 2], [N, N, A]), ([2], [N, D]), ([1, 1, 2], [N, N, N, A]), ([1], [N, N]), ([], [N])]
    dfa = rpni(data, alphabet_size=4, alphabet=("none", "key", "door", "bell"))
    assert dfa.alphabet == ("none", "key", "door", "bell")
    assert dfa.num_states == 4
    assert (dfa.delta[:, 3] == torch.arange(4)).all()
    assert dfa.output([[1, 1, 1, 2], [2, 1], [3, 1, 3]]).tolist() == [A, D, N]


def test_prefix_tree_shares_prefixes():
    tree = PrefixTree([([0, 1], True), ([0, 2], False), ([0], Output.NEUTRAL)], alphabet_size=3)
    assert tree.num_nodes == 4
    assert list(tree.output) == [-1, N, A, N]


def reference_rpni(samples, size):
    """Textbook RPNI on an explicit partition of the prefix tree (quadratic, for small samples):
    blue blocks in (red index, symbol) order, each merged into the first compatible red block."""
    labels = {}
    prefixes = {()}
    for seq, label in samples:
        prefixes.update(tuple(seq[:i]) for i in range(len(seq) + 1))
        if isinstance(label, list):
            labels.update((tuple(seq[:i]), o) for i, o in enumerate(label))
        else:
            labels[tuple(seq)] = A if label is True else N if label is False else int(label)
    nodes = sorted(prefixes, key=lambda p: (len(p), p))
    index = {p: i for i, p in enumerate(nodes)}
    children = [{a: index[p + (a,)] for a in range(size) if p + (a,) in index} for p in nodes]

    def block_of(partition, x):
        while partition[x] != x:
            x = partition[x]
        return x

    def merged(partition, x, y):
        partition = list(partition)
        pending = [(x, y)]
        while pending:
            u, v = (block_of(partition, n) for n in pending.pop())
            if u == v:
                continue
            partition[max(u, v)] = min(u, v)
            members = [n for n in range(len(nodes)) if block_of(partition, n) == min(u, v)]
            for a in range(size):
                kids = [children[n][a] for n in members if a in children[n]]
                pending.extend((kids[0], k) for k in kids[1:])
        outputs = {}
        for n, p in enumerate(nodes):
            if p in labels and outputs.setdefault(block_of(partition, n), labels[p]) != labels[p]:
                return None
        return partition

    partition = list(range(len(nodes)))
    red = [0]
    while True:
        blue = None
        for r in red:
            members = [n for n in range(len(nodes)) if block_of(partition, n) == block_of(partition, r)]
            for a in range(size):
                kids = [children[n][a] for n in members if a in children[n]]
                if kids and all(block_of(partition, kids[0]) != block_of(partition, q) for q in red):
                    blue = kids[0]
                    break
            if blue is not None:
                break
        if blue is None:
            break
        for r in red:
            candidate = merged(partition, r, blue)
            if candidate is not None:
                partition = candidate
                break
        else:
            red.append(blue)
    state = {block_of(partition, r): i for i, r in enumerate(red)}
    delta = [[i] * size for i in range(len(red))]
    out = [N] * len(red)
    for n, p in enumerate(nodes):
        q = state[block_of(partition, n)]
        for a, k in children[n].items():
            delta[q][a] = state[block_of(partition, k)]
        if p in labels:
            out[q] = labels[p]
    out = torch.tensor(out)
    return DFA(delta, out == A, out == D).minimize()


@settings(max_examples=60, deadline=None)
@given(st.integers(2, 8), st.sampled_from([2, 3]), st.integers(0, 10**6), st.integers(1, 25), st.booleans())
def test_matches_textbook_rpni_on_sparse_samples(num_states, alphabet_size, seed, count, whole_labels):
    """Sparse samples leave several red states compatible, so the merge order decides the result."""
    target = random_dfa(num_states, alphabet_size, seed)
    samples = random_strings(target, count, max_length=6, seed=seed)
    if whole_labels:
        samples = [(seq, labels[-1] == A) for seq, labels in samples]
    assert rpni(samples, alphabet_size=alphabet_size) == reference_rpni(samples, alphabet_size)


@pytest.mark.parametrize("samples, message", [
    ([([1, 2], True), (["a", "b"], True)], r"sample 1: sequence must hold ints, got \['a', 'b'\]"),
    ([([1], ["accept", "neutral"])], r"sample 0: per-prefix labels must be Output values 0/1/2, got \['accept'"),
])
def test_string_symbols_and_labels_name_the_sample(samples, message):
    with pytest.raises((TypeError, ValueError), match=message):
        rpni(samples)


def test_a_huge_alphabet_is_refused_before_allocating_it():
    with pytest.raises(ValueError, match="alphabet_size must be at most 65,536"):
        rpni([([1, 2], True)], alphabet_size=10**9)
    with pytest.raises(ValueError, match="symbols must be below 65,536"):
        rpni([([10**9], True)])
