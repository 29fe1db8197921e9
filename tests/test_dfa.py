import json
from collections import deque

import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st

from torchrl_automaton.automata import DFA, Output
from torchrl_automaton.automata.samples import label_prefixes, random_dfa


def raw_dfa(num_states, alphabet_size, seed):
    """A random, not necessarily minimal DFA."""
    g = torch.Generator().manual_seed(seed)
    delta = torch.randint(num_states, (num_states, alphabet_size), generator=g)
    out = torch.randint(3, (num_states,), generator=g)
    return DFA(delta, out == 1, out == 2)


dfas = st.builds(raw_dfa, st.integers(1, 12), st.integers(1, 4), st.integers(0, 10_000))


def words(alphabet_size, max_length=8):
    return st.lists(st.integers(0, alphabet_size - 1), max_size=max_length)


def test_run_step_accepts_output_agree_with_hand_simulation():
    dfa = DFA.from_transitions(4, ("none", "a", "b"), {(0, 1): 1, (0, 2): 3, (1, 2): 2},
                               accepting=[2], dead=[3])
    seqs = torch.tensor([[1, 0, 2], [2, 1, 1], [0, 0, 0], [1, 1, 1]])
    assert dfa.run(seqs).tolist() == [2, 3, 0, 1]
    assert dfa.run(seqs, return_all=True)[0].tolist() == [0, 1, 1, 2]
    assert dfa.accepts(seqs).tolist() == [True, False, False, False]
    assert dfa.output(seqs).tolist() == [Output.ACCEPT, Output.DEAD, Output.NEUTRAL, Output.NEUTRAL]
    assert dfa.step(torch.tensor([0, 1]), torch.tensor([1, 2])).tolist() == [1, 2]
    # list input of ragged sequences gives the same finals as the tensor path
    assert dfa.run([[1, 0, 2], [2], []]).tolist() == [2, 3, 0]


@given(dfas, st.data())
def test_batched_run_matches_sequential_steps(dfa, data):
    seqs = data.draw(st.lists(words(dfa.alphabet_size, 6).filter(lambda w: len(w) == 6), min_size=1, max_size=5))
    batch = torch.tensor(seqs).reshape(len(seqs), 1, 6)  # a [B, 1, T] batch shape
    finals = dfa.run(batch)
    assert finals.shape == (len(seqs), 1)
    for i, seq in enumerate(seqs):
        state = torch.tensor(0)
        for symbol in seq:
            state = dfa.step(state, torch.tensor(symbol))
        assert int(finals[i, 0]) == int(state)


def test_out_of_range_inputs_raise():
    dfa = DFA([[0, 1], [1, 1]], [False, True])
    with pytest.raises(ValueError, match=r"symbols must lie in \[0, 2\)"):
        dfa.run(torch.tensor([[0, 2]]))
    with pytest.raises(ValueError, match="symbols must lie"):
        dfa.run([[3]])
    with pytest.raises(ValueError, match="states must lie"):
        dfa.step(torch.tensor([5]), torch.tensor([0]))
    with pytest.raises(TypeError, match="integer"):
        dfa.step(torch.tensor([0]), torch.tensor([0.5]))


@pytest.mark.parametrize("kwargs, error, match", [
    ({"delta": [[0, 2]], "accepting": [False]}, ValueError, "delta entries"),
    ({"delta": [[0.0]], "accepting": [False]}, TypeError, "integers"),
    ({"delta": [0, 0], "accepting": [False]}, ValueError, "2 dimension"),
    ({"delta": [[0]], "accepting": [False, True]}, ValueError, "one entry per state"),
    ({"delta": [[0]], "accepting": [True], "dead": [True]}, ValueError, "both accepting and dead"),
    ({"delta": [[0]], "accepting": [1]}, TypeError, "booleans"),
    ({"delta": [[0, 0]], "accepting": [False], "alphabet": ("a",)}, ValueError, "alphabet has 1"),
    ({"delta": [[0, 0]], "accepting": [False], "alphabet": ("a", "a")}, ValueError, "distinct"),
])
def test_constructor_validates(kwargs, error, match):
    with pytest.raises(error, match=match):
        DFA(**kwargs)


def test_from_transitions_completes_with_self_loops():
    dfa = DFA.from_transitions(3, 2, {(0, 1): 1}, accepting=[1])
    assert dfa.delta.tolist() == [[0, 1], [1, 1], [2, 2]]
    with pytest.raises(ValueError, match="outside"):
        DFA.from_transitions(2, 2, {(0, 2): 1})


@given(dfas)
def test_canonical_is_invariant_under_renumbering(dfa):
    g = torch.Generator().manual_seed(dfa.num_states)
    perm = torch.cat([torch.zeros(1, dtype=torch.long), 1 + torch.randperm(dfa.num_states - 1, generator=g)])
    inverse = torch.empty_like(perm)
    inverse[perm] = torch.arange(dfa.num_states)
    # state q of dfa becomes state inverse[q]; the initial state stays 0
    shuffled = DFA(inverse[dfa.delta[perm]], dfa.accepting[perm], dfa.dead[perm], dfa.alphabet)
    assert shuffled.canonical() == dfa.canonical()


@given(dfas)
def test_canonical_numbers_states_in_bfs_order(dfa):
    # BFS over symbols in alphabet order: scanning [0] + delta row by row meets the states in the
    # order 0, 1, 2, ... (a depth-first numbering is canonical too, but not this one).
    canonical = dfa.canonical()
    seen = []
    for q in [0] + canonical.delta.flatten().tolist():
        if q not in seen:
            seen.append(q)
    assert seen == list(range(canonical.num_states))
    assert canonical.equivalent(dfa) is None


def test_canonical_numbering_of_a_hand_made_dfa():
    # 0 -a-> 3 -a-> 1 (accepting), 0 -b-> 2 -a-> 4 (dead); 5 is unreachable. BFS numbers the depth-1
    # states 3, 2 as 1, 2 and then their successors in that order: 1 → 3 and 4 → 4.
    dfa = DFA([[3, 2], [1, 1], [4, 4], [1, 3], [4, 4], [5, 5]], [False, True, False, False, False, False],
              [False, False, False, False, True, False])
    canonical = dfa.canonical()
    assert canonical.delta.tolist() == [[1, 2], [3, 1], [4, 4], [3, 3], [4, 4]]
    assert canonical.accepting.tolist() == [False, False, False, True, False]
    assert canonical.dead.tolist() == [False, False, False, False, True]


@settings(max_examples=60)
@given(dfas, st.data())
def test_minimize_is_equivalent_minimal_and_idempotent(dfa, data):
    small = dfa.minimize()
    assert small.equivalent(dfa) is None
    assert small.num_states <= dfa.num_states
    assert small.minimize() == small
    for word in data.draw(st.lists(words(dfa.alphabet_size), max_size=10)):
        assert label_prefixes(small, word) == label_prefixes(dfa, word)
    # minimal: every pair of states is distinguishable
    for p in range(small.num_states):
        for q in range(p + 1, small.num_states):
            assert _separable(small, p, q)


def _separable(dfa, p, q):
    rows, out = dfa.delta.tolist(), dfa.outputs.tolist()
    seen, queue = {(p, q)}, deque([(p, q)])
    while queue:
        a, b = queue.popleft()
        if out[a] != out[b]:
            return True
        for s in range(dfa.alphabet_size):
            nxt = (rows[a][s], rows[b][s])
            if nxt not in seen:
                seen.add(nxt)
                queue.append(nxt)
    return False


@settings(max_examples=60)
@given(dfas, dfas)
def test_equivalence_counterexample_is_real_and_shortest(a, b):
    if a.alphabet_size != b.alphabet_size:
        with pytest.raises(ValueError, match="alphabet sizes differ"):
            a.equivalent(b)
        return
    word = a.equivalent(b)
    if word is None:
        assert a.minimize() == b.minimize()
        return
    assert int(a.output([word])[0]) != int(b.output([word])[0])
    # no shorter word separates them
    for length in range(len(word)):
        for prefix in _all_words(a.alphabet_size, length):
            assert int(a.output([prefix])[0]) == int(b.output([prefix])[0])


def word_detector(word, alphabet_size):
    """The DFA accepting exactly ``word``: a chain of prefixes, then a rejecting sink."""
    length, sink = len(word), len(word) + 1
    delta = torch.full((length + 2, alphabet_size), sink, dtype=torch.long)
    for i, symbol in enumerate(word):
        delta[i, symbol] = i + 1
    accepting = torch.zeros(length + 2, dtype=torch.bool)
    accepting[length] = True
    return DFA(delta, accepting)


@given(st.integers(2, 4).flatmap(lambda size: st.tuples(st.just(size), words(size, max_length=8))))
def test_equivalence_counterexample_is_the_only_separating_word(size_and_word):
    # Only ``word`` tells its detector from the empty language, so it is the counterexample, in
    # reading order (a word read backwards is another word, accepted by neither).
    size, word = size_and_word
    detector, empty = word_detector(word, size), DFA([[0] * size], [False])
    assert detector.equivalent(empty) == word
    assert empty.equivalent(detector) == word
    assert detector.equivalent(word_detector(word, size)) is None


def test_equivalence_counterexample_is_read_from_the_initial_state():
    a = word_detector([1, 2, 0, 2], 3)
    b = word_detector([1, 2, 0, 1], 3)
    word = a.equivalent(b)
    assert word == [1, 2, 0, 1]  # shortlex least of the two separating words
    assert a.output([word]).tolist() != b.output([word]).tolist()


def _all_words(size, length):
    if length == 0:
        yield []
        return
    for w in _all_words(size, length - 1):
        for s in range(size):
            yield w + [s]


@given(dfas)
def test_distance_to_accept_matches_brute_force(dfa):
    dist = dfa.distance_to_accept().tolist()
    for q in range(dfa.num_states):
        best = -1
        frontier, seen, depth = {q}, {q}, 0
        while frontier:
            if any(bool(dfa.accepting[s]) for s in frontier):
                best = depth
                break
            frontier = {int(t) for s in frontier for t in dfa.delta[s]} - seen
            seen |= frontier
            depth += 1
        assert dist[q] == best


@given(dfa=dfas)
def test_json_round_trip(tmp_path_factory, dfa):
    path = tmp_path_factory.mktemp("dfa") / "dfa.json"
    dfa.save(path)
    assert DFA.load(path) == dfa
    assert not list(path.parent.glob(".*.tmp"))  # the atomic write left no temporary behind


@pytest.mark.parametrize("field, value, match", [
    ("format", "something", "field 'format'"),
    ("version", 99, "field 'version'"),
    ("delta", [[0, 5], [0, 0]], "field 'delta'"),
    ("delta", "nope", "field 'delta'"),
    ("alphabet", [1, 2], "field 'alphabet'"),
    ("accepting", [7], "field 'accepting'"),
    ("dead", "x", "field 'dead'"),
    # JSON booleans are Python ints (True == 1): a document spelling states as true/false is refused
    ("delta", [[False, True], [True, True]], "field 'delta'"),
    ("accepting", [True], "field 'accepting'"),
    ("dead", [False], "field 'dead'"),
])
def test_malformed_json_names_the_field(field, value, match):
    doc = DFA([[0, 1], [1, 1]], [False, True], alphabet=("a", "b")).to_dict()
    doc[field] = value
    with pytest.raises(ValueError, match=match):
        DFA.from_json(json.dumps(doc))


def test_missing_field_and_bad_json():
    doc = DFA([[0]], [True]).to_dict()
    del doc["dead"]
    with pytest.raises(ValueError, match="field 'dead' is missing"):
        DFA.from_dict(doc)
    with pytest.raises(ValueError, match="not valid JSON"):
        DFA.from_json("{not json")
    doc = DFA([[0, 1], [1, 1]], [False, True]).to_dict()
    doc["dead"] = [1]
    with pytest.raises(ValueError, match="share states"):
        DFA.from_dict(doc)


def test_dot_and_png(tmp_path):
    dfa = random_dfa(6, 3, seed=1)
    dot = dfa.to_dot()
    assert dot.startswith("digraph DFA {")
    edges = {(q, int(t)) for q in range(dfa.num_states) for t in dfa.delta[q]}
    assert dot.count(" -> ") == len(edges) + 1  # + the start arrow
    path = tmp_path / "dfa.png"
    dfa.draw(path)
    assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


@given(dfas)
def test_aalpy_round_trip_keeps_the_accepted_language(dfa):
    binary = DFA(dfa.delta, dfa.accepting, torch.zeros_like(dfa.dead), dfa.alphabet)
    model = binary.to_aalpy()
    back = DFA.from_aalpy(model, alphabet=binary.alphabet)
    assert back.equivalent(binary) is None
    for word in _all_words(dfa.alphabet_size, 3):
        if word:
            assert model.execute_sequence(model.initial_state, word)[-1] == bool(binary.accepts([word])[0])


def test_equality_is_structural():
    a = DFA([[0, 1], [1, 1]], [False, True])
    assert a == DFA(torch.tensor([[0, 1], [1, 1]]), torch.tensor([False, True]))
    assert a != DFA([[0, 1], [1, 0]], [False, True])
    assert a != DFA([[0, 1], [1, 1]], [False, True], alphabet=("x", "y"))
    neutral, dead = DFA([[0]], [False]), DFA([[0]], [False], dead=[True])
    assert neutral != dead and dead == DFA([[0]], [False], dead=[True])
