"""The smallest consistent DFA by SAT (automata/sat.py): consistent, no smaller consistent DFA
exists (checked by enumeration), deterministic, exact on characteristic samples, and the
fewest-transitions tie-break."""

from __future__ import annotations

import itertools

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from labelled_samples import three_valued

from torchrl_automaton.automata import DFA, Output, edsm, rpni, sat_dfa
from torchrl_automaton.automata.rpni import tree_arrays
from torchrl_automaton.automata.samples import characteristic_sample, label_prefixes, random_dfa, random_strings
from torchrl_automaton.automata.sat import _differ, conflict_clique, shortlex_tree

N, A, D = int(Output.NEUTRAL), int(Output.ACCEPT), int(Output.DEAD)


def _consistent(delta: list[list[int]], outputs: list[int], samples) -> bool:
    for seq, labels in samples:
        state = 0
        if outputs[state] != labels[0]:
            return False
        for symbol, label in zip(seq, labels[1:]):
            state = delta[state][symbol]
            if outputs[state] != label:
                return False
    return True


def _some_consistent_dfa(num_states: int, alphabet_size: int, samples) -> bool:
    """Whether any ``num_states``-state DFA reproduces every labelled prefix (enumeration)."""
    for flat in itertools.product(range(num_states), repeat=num_states * alphabet_size):
        delta = [list(flat[q * alphabet_size:(q + 1) * alphabet_size]) for q in range(num_states)]
        for outputs in itertools.product((N, A, D), repeat=num_states):
            if _consistent(delta, list(outputs), samples):
                return True
    return False


@settings(max_examples=60, deadline=None)
@given(st.sampled_from([2, 3, 6]), st.data())
def test_result_reproduces_every_labelled_prefix_and_is_no_larger_than_the_mergers(alphabet_size, data):
    samples = three_valued(data, alphabet_size, max_sequences=10, max_length=7)
    dfa = sat_dfa(samples, alphabet_size=alphabet_size)
    for seq, labels in samples:
        assert label_prefixes(dfa, seq) == labels
    assert dfa.num_states <= min(rpni(samples, alphabet_size=alphabet_size).num_states,
                                 edsm(samples, alphabet_size=alphabet_size).num_states)


@settings(max_examples=25, deadline=None)
@given(st.integers(2, 4), st.integers(0, 10**6), st.integers(3, 12))
def test_no_dfa_with_one_state_fewer_is_consistent(num_states, seed, count):
    """Samples of a random binary-alphabet target; the states below the result's, enumerated."""
    target = random_dfa(num_states, 2, seed)
    samples = random_strings(target, count, max_length=6, seed=seed)
    dfa = sat_dfa(samples, alphabet_size=2)
    assert _consistent(dfa.delta.tolist(), dfa.outputs.tolist(), samples)
    if dfa.num_states > 1:
        assert not _some_consistent_dfa(dfa.num_states - 1, 2, samples)


@settings(max_examples=25, deadline=None)
@given(st.sampled_from([2, 4]), st.data(), st.randoms(use_true_random=False))
def test_result_is_independent_of_sample_order_and_duplicates(alphabet_size, data, rng):
    samples = three_valued(data, alphabet_size, max_sequences=16, max_length=7)
    reference = sat_dfa(samples, alphabet_size=alphabet_size).to_json()
    shuffled = samples + [rng.choice(samples) for _ in range(8)]
    rng.shuffle(shuffled)
    assert sat_dfa(shuffled, alphabet_size=alphabet_size).to_json() == reference


@pytest.mark.parametrize("alphabet_size", [2, 3])
@settings(max_examples=12, deadline=None)
@given(num_states=st.integers(2, 8), seed=st.integers(0, 10**6), extra=st.integers(0, 60))
def test_identifies_target_from_characteristic_sample_and_supersets(alphabet_size, num_states, seed, extra):
    target = random_dfa(num_states, alphabet_size, seed)
    sample = characteristic_sample(target)
    assert sat_dfa(sample, alphabet_size=alphabet_size) == target
    superset = sample + random_strings(target, extra, max_length=10, seed=seed + 1)
    assert sat_dfa(superset, alphabet_size=alphabet_size) == target


def test_the_smallest_dfa_where_the_mergers_learn_a_larger_one():
    """Prefix tree: ε A, 0 D, 1 D, 01 D, 10 A, 100 D, 1000 D. RPNI makes 0 red (D against ε's
    A), then merges its first blue node, 1, into 0 (both dead, nothing below them conflicts).
    From then on 10 (A) fits neither ε (its subtree would put 1000's D on 0·0's A) nor 0, nor
    does 100 fit any red state: 4 states, and EDSM ends with 4 too. The smallest consistent
    DFA has 3: {ε, 10} accepting, {0, 01, 100, 1000} and {1} dead, 1 then 0 back to the start."""
    samples = [([0, 1], [A, D, D]), ([1], [A, D]), ([1, 0, 0, 0], [A, D, A, D, D])]
    target = DFA([[1, 2], [1, 1], [0, 2]], accepting=[True, False, False], dead=[False, True, True])
    assert rpni(samples, alphabet_size=2).num_states == 4
    assert edsm(samples, alphabet_size=2).num_states == 4
    assert sat_dfa(samples, alphabet_size=2) == target
    assert sat_dfa(samples, alphabet=("x", "y")).alphabet == ("x", "y")


def test_of_the_smallest_dfas_the_one_with_fewest_leaving_transitions_is_kept():
    """``1`` then ``1`` accepts, with ``0`` seen only from the start (it keeps it neutral). Two
    3-state DFAs are consistent with the sample: ``0`` a self-loop at the start, or ``0`` to the
    middle state (also neutral, and the sample never says otherwise). The first leaves its state
    on 2 transitions (``1`` from the start, ``1`` from the middle), the second on 3."""
    samples = [([1, 1], [N, N, A]), ([0], [N, N])]
    dfa = sat_dfa(samples, alphabet_size=2)
    assert dfa.num_states == 3
    assert dfa.delta.tolist()[0][0] == 0
    assert dfa.output([[0, 1, 1], [1, 1]]).tolist() == [A, A]


def test_the_conflict_clique_holds_only_nodes_some_suffix_separates():
    samples = [([1, 2], [N, N, A]), ([2], [N, D]), ([1, 1, 2], [N, N, N, A]), ([1], [N, N])]
    child, output, size = tree_arrays(samples, 3)
    rows, outputs = shortlex_tree(child, output, size)
    clique = conflict_clique(rows, outputs, limit=10)
    assert len(clique) >= 3  # the start, an accepting and a dead node
    for u, v in itertools.combinations(clique, 2):
        assert _differ(rows, outputs, u, v)
    assert _differ(rows, outputs, 0, 1)  # ε·2 is dead, 1·2 accepts
    assert not _differ(rows, outputs, 1, 3)  # "1" and "1 1": no suffix of both tells them apart


def test_a_budget_too_small_for_any_call_returns_rpnis_automaton():
    target = random_dfa(6, 3, seed=4)
    samples = random_strings(target, 40, max_length=8, seed=4)
    dfa = sat_dfa(samples, alphabet_size=3, conflict_budget=1)
    for seq, labels in samples:
        assert label_prefixes(dfa, seq) == labels
    assert dfa.num_states <= rpni(samples, alphabet_size=3).num_states


@pytest.mark.parametrize("samples, kwargs, error, match", [
    ([([0, 5], True)], {"alphabet_size": 3}, ValueError, r"symbols must lie in \[0, 3\)"),
    ([([0, 1.0], True)], {}, TypeError, "must hold ints"),
    ([([1, 2], [N, N, A]), ([1, 2, 0], [N, N, D, D])], {}, ValueError, r"conflicting labels for prefix \[1, 2\]"),
    ([([0], True)], {"alphabet_size": 1, "alphabet": ("a", "b")}, ValueError, "alphabet has 2 names"),
    ([([0], True)], {"solver": "zchaff"}, ValueError, "solver must be one of"),
    ([([0], True)], {"conflict_budget": 0}, ValueError, "conflict_budget must be a positive int"),
    ([([0], True)], {"conflict_budget": 2.5}, ValueError, "conflict_budget must be a positive int"),
])
def test_bad_input_is_refused(samples, kwargs, error, match):
    with pytest.raises(error, match=match):
        sat_dfa(samples, **kwargs)
