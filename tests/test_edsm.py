"""Blue-fringe EDSM (automata/edsm.py): consistent, deterministic, exact on characteristic
samples, and a merge RPNI does not make."""

from __future__ import annotations

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from labelled_samples import three_valued

from torchrl_automaton.automata import DFA, Output, edsm, rpni
from torchrl_automaton.automata.samples import characteristic_sample, label_prefixes, random_dfa, random_strings

N, A, D = int(Output.NEUTRAL), int(Output.ACCEPT), int(Output.DEAD)


@settings(max_examples=60, deadline=None)
@given(st.sampled_from([2, 3, 6]), st.data())
def test_result_reproduces_every_labelled_prefix(alphabet_size, data):
    samples = three_valued(data, alphabet_size)
    dfa = edsm(samples, alphabet_size=alphabet_size)
    for seq, labels in samples:
        assert label_prefixes(dfa, seq) == labels


@settings(max_examples=30, deadline=None)
@given(st.integers(2, 12), st.sampled_from([2, 5]), st.integers(0, 10**6), st.booleans())
def test_whole_string_labels_are_reproduced(num_states, alphabet_size, seed, as_bool):
    target = random_dfa(num_states, alphabet_size, seed)
    samples = [(seq, labels[-1] == A if as_bool else Output(labels[-1]))
               for seq, labels in random_strings(target, 80, max_length=9, seed=seed)]
    dfa = edsm(samples, alphabet_size=alphabet_size)
    got = dfa.output([seq for seq, _ in samples]).tolist()
    for (_, label), out in zip(samples, got):
        assert (out == A) == label if as_bool else out == label


@settings(max_examples=25, deadline=None)
@given(st.sampled_from([2, 4]), st.data(), st.randoms(use_true_random=False))
def test_result_is_independent_of_sample_order_and_duplicates(alphabet_size, data, rng):
    samples = three_valued(data, alphabet_size, max_sequences=20)
    reference = edsm(samples, alphabet_size=alphabet_size).to_json()
    shuffled = samples + [rng.choice(samples) for _ in range(10)]
    rng.shuffle(shuffled)
    assert edsm(shuffled, alphabet_size=alphabet_size).to_json() == reference


@pytest.mark.parametrize("alphabet_size", [2, 3, 8])
@settings(max_examples=15, deadline=None)
@given(num_states=st.integers(2, 20), seed=st.integers(0, 10**6), extra=st.integers(0, 200))
def test_identifies_target_from_characteristic_sample_and_supersets(alphabet_size, num_states, seed, extra):
    target = random_dfa(num_states, alphabet_size, seed)
    sample = characteristic_sample(target)
    assert edsm(sample, alphabet_size=alphabet_size) == target
    superset = sample + random_strings(target, extra, max_length=12, seed=seed + 1)
    assert edsm(superset, alphabet_size=alphabet_size) == target


def test_evidence_picks_a_later_merge_that_refutes_rpnis_first_one():
    """The target: q0 neutral, q1 and q2 accepting; 0: q0→q1→q2→q0, 1: q0→q2, q1→q0, q2→q2.

    Prefix tree: ε N, 0 A, 00 A, 000 N, 01 N, 011 A, 0110 N, 1 A. Both learners first make 0
    red (accept against ε's neutral). RPNI then takes the first blue, 1, and merges it into the
    red 0 (both accept, node 1 has nothing below it): 1 and 0 become one state, so ``1 0`` is
    accepting like ``0 0``. EDSM scores all pairs instead: 1 → 0 unites one agreement (A=A),
    00 → 0 is refused (000 N against 00 A), 01 → ε unites two (01 N with ε, 011 A with 1). It
    merges 01 into ε; that hangs 0110 (N) under node 1 as ``1 0``, which now refutes 1 → 0
    (``1 0`` N against ``0 0`` A), so 1 becomes red: the target.
    """
    samples = [([], [N]), ([0, 1, 1, 0], [N, A, N, A, N]), ([1], [N, A]), ([0, 0, 0], [N, A, A, N])]
    target = DFA([[1, 2], [2, 0], [0, 2]], accepting=[False, True, True], dead=[False, False, False])
    by_rpni, by_edsm = rpni(samples, alphabet_size=2), edsm(samples, alphabet_size=2)
    assert by_edsm == target
    assert by_rpni.equivalent(target) is not None
    assert by_rpni.output([[1, 0]]).tolist() == [A] and by_edsm.output([[1, 0]]).tolist() == [N]


def test_learns_the_quest_task_from_traces_and_completes_with_self_loops():
    data = [([1, 2], [N, N, A]), ([2], [N, D]), ([1, 1, 2], [N, N, N, A]), ([1], [N, N]), ([], [N])]
    dfa = edsm(data, alphabet_size=4, alphabet=("none", "key", "door", "bell"))
    assert dfa.alphabet == ("none", "key", "door", "bell")
    assert dfa.output([[1, 1, 1, 2], [2, 1], [3, 1, 3]]).tolist() == [A, D, N]


@settings(max_examples=40, deadline=None)
@given(st.sampled_from([2, 3, 6]), st.data())
def test_backends_agree(alphabet_size, data):
    pytest.importorskip("numba")
    samples = three_valued(data, alphabet_size)
    python = edsm(samples, alphabet_size=alphabet_size, backend="python").to_json()
    assert python == edsm(samples, alphabet_size=alphabet_size, backend="numba").to_json()


@pytest.mark.parametrize("samples, kwargs, error, match", [
    ([([0, 5], True)], {"alphabet_size": 3}, ValueError, r"symbols must lie in \[0, 3\)"),
    ([([0, 1.0], True)], {}, TypeError, "must hold ints"),
    ([([0, 1], [N, N])], {}, ValueError, "2 per-prefix labels for a sequence of length 2"),
    ([([1, 2], [N, N, A]), ([1, 2, 0], [N, N, D, D])], {}, ValueError, r"conflicting labels for prefix \[1, 2\]"),
    ([([0], True)], {"alphabet_size": 1, "alphabet": ("a", "b")}, ValueError, "alphabet has 2 names"),
    ([([0], True)], {"backend": "fortran"}, ValueError, "backend must be one of"),
])
def test_bad_input_is_refused(samples, kwargs, error, match):
    with pytest.raises(error, match=match):
        edsm(samples, **kwargs)
