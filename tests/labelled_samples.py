"""A hypothesis draw of three-valued labelled samples, for the tests of the automaton learners."""

from __future__ import annotations

from hypothesis import strategies as st

from torchrl_automaton.automata import Output

N, A, D = int(Output.NEUTRAL), int(Output.ACCEPT), int(Output.DEAD)


def three_valued(data, alphabet_size: int, max_sequences: int = 12, max_length: int = 9) -> list:
    """Sequences whose every prefix carries one drawn output (neutral most often), so that
    merges are refused and scored in every pattern; a prefix shared by two sequences has one output."""
    sequences = data.draw(st.lists(st.lists(st.integers(0, alphabet_size - 1), max_size=max_length), min_size=1,
                                   max_size=max_sequences))
    outputs: dict[tuple[int, ...], int] = {}
    return [(seq, [outputs.setdefault(tuple(seq[:i]), data.draw(st.sampled_from([N, N, A, D])))
                   for i in range(len(seq) + 1)]) for seq in sequences]
