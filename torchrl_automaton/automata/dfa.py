"""A complete, dense, three-output deterministic finite automaton.

States are numbered from 0 (the initial state); ``delta[q, a]`` is the successor of ``q`` on
symbol ``a``. Every state has an :class:`Output`: ``ACCEPT`` (task done), ``DEAD`` (task failed,
absorbing in the automata this project learns) or ``NEUTRAL``. Classic binary DFAs are the
special case without dead states.
"""

from __future__ import annotations

import json
import os
from collections import deque
from enum import IntEnum
from pathlib import Path
from typing import Sequence

import torch

from torchrl_automaton._atomic import json_load_safe, json_loads_safe, write_atomic

__all__ = ["DFA", "MAX_TRANSITIONS", "Output"]

JSON_FORMAT = "torchrl_automaton.dfa"
JSON_VERSION = 1
#: the most transitions (states × symbols) a DFA document may hold. Task automata have a few
#: states (RPNI learns 3–10 here); a document past this is refused from its shape before any
#: row is checked, since every later use (drawing, the product, the teacher's table) grows with it.
MAX_TRANSITIONS = 100_000


class Output(IntEnum):
    """What a state (or a labelled prefix) says about the task."""

    NEUTRAL = 0
    ACCEPT = 1
    DEAD = 2


def _as_tensor(value, dtype: torch.dtype, name: str, ndim: int) -> torch.Tensor:
    if isinstance(value, torch.Tensor):
        if value.is_floating_point() or value.is_complex():
            raise TypeError(f"{name} must hold integers or booleans, got dtype {value.dtype}")
        if dtype == torch.bool and value.dtype != torch.bool:
            raise TypeError(f"{name} must be a bool tensor, got dtype {value.dtype}")
        tensor = value.detach().to("cpu", dtype)
    else:
        try:
            tensor = torch.as_tensor(value)
        except (TypeError, ValueError, RuntimeError) as err:
            raise TypeError(f"{name} must be a tensor or nested sequence, got {type(value).__name__}") from err
        if tensor.is_floating_point():
            raise TypeError(f"{name} must hold integers or booleans, got floats")
        if dtype == torch.bool and tensor.dtype != torch.bool:
            raise TypeError(f"{name} must hold booleans, got {tensor.dtype}")
        tensor = tensor.to(dtype)
    if tensor.ndim != ndim:
        raise ValueError(f"{name} must have {ndim} dimension(s), got shape {tuple(tensor.shape)}")
    return tensor.contiguous()


class DFA:
    """A complete DFA over symbols ``0..Σ-1`` with accepting and dead (rejecting sink) states.

    Args:
        delta: long tensor ``[Q, Σ]``, ``delta[q, a]`` the successor of ``q`` on ``a``.
        accepting: bool tensor ``[Q]``.
        dead: bool tensor ``[Q]``, disjoint from ``accepting``.
        alphabet: ``Σ`` symbol names; defaults to ``("0", "1", ...)``.

    The initial state is 0. The automaton is complete by construction; learners and builders
    that only know some transitions complete it with self-loops (see :meth:`from_transitions`).

    Example:
        >>> import torch
        >>> from torchrl_automaton.automata import DFA, Output
        >>> # "none", "a", "b": accept after an "a" then a "b"; "b" first is fatal.
        >>> dfa = DFA.from_transitions(
        ...     4, ("none", "a", "b"), {(0, 1): 1, (0, 2): 3, (1, 2): 2},
        ...     accepting=[2], dead=[3])
        >>> dfa.run([[1, 0, 2], [2]]).tolist()
        [2, 3]
        >>> dfa.accepts([[1, 2], [1]]).tolist()
        [True, False]
        >>> Output(int(dfa.output([[2, 1]])[0])).name
        'DEAD'
    """

    def __init__(
        self,
        delta: torch.Tensor | Sequence[Sequence[int]],
        accepting: torch.Tensor | Sequence[bool],
        dead: torch.Tensor | Sequence[bool] | None = None,
        alphabet: Sequence[str] | None = None,
    ) -> None:
        delta = _as_tensor(delta, torch.long, "delta", 2)
        num_states, alphabet_size = delta.shape
        if num_states == 0 or alphabet_size == 0:
            raise ValueError(f"delta must be non-empty [Q, Σ], got shape {tuple(delta.shape)}")
        if delta.min() < 0 or delta.max() >= num_states:
            raise ValueError(f"delta entries must be states in [0, {num_states}), got range "
                             f"[{int(delta.min())}, {int(delta.max())}]")
        accepting = _as_tensor(accepting, torch.bool, "accepting", 1)
        dead = torch.zeros(num_states, dtype=torch.bool) if dead is None else _as_tensor(dead, torch.bool, "dead", 1)
        for name, flags in (("accepting", accepting), ("dead", dead)):
            if flags.shape[0] != num_states:
                raise ValueError(f"{name} must have one entry per state ({num_states}), got {flags.shape[0]}")
        both = (accepting & dead).nonzero().flatten().tolist()
        if both:
            raise ValueError(f"states {both} are both accepting and dead")
        if alphabet is None:
            alphabet = tuple(str(a) for a in range(alphabet_size))
        elif isinstance(alphabet, str) or not all(isinstance(a, str) for a in alphabet):
            raise TypeError("alphabet must be a sequence of symbol names (str)")
        alphabet = tuple(alphabet)
        if len(alphabet) != alphabet_size:
            raise ValueError(f"alphabet has {len(alphabet)} names but delta has {alphabet_size} symbols")
        if len(set(alphabet)) != len(alphabet):
            raise ValueError(f"alphabet names must be distinct, got {alphabet}")
        self.delta = delta
        self.accepting = accepting
        self.dead = dead
        self.alphabet = alphabet

    # ------------------------------------------------------------------ construction
    @classmethod
    def from_transitions(
        cls,
        num_states: int,
        alphabet: Sequence[str] | int,
        transitions: dict[tuple[int, int], int],
        accepting: Sequence[int] = (),
        dead: Sequence[int] = (),
    ) -> "DFA":
        """Build a DFA from a partial transition map, completing it with self-loops.

        A missing ``(q, a)`` stays in ``q``: an event the automaton does not know about does
        not change task progress (the same rule completes automata learned by :func:`rpni`).
        ``alphabet`` is a tuple of names or a number of symbols; ``accepting``/``dead`` list states.
        """
        if isinstance(alphabet, int):
            alphabet = tuple(str(a) for a in range(alphabet))
        size = len(alphabet)
        delta = torch.arange(num_states).unsqueeze(1).repeat(1, size)
        for (q, a), target in transitions.items():
            if not (0 <= q < num_states and 0 <= a < size and 0 <= target < num_states):
                raise ValueError(f"transition ({q}, {a}) -> {target} is outside {num_states} states × {size} symbols")
            delta[q, a] = target
        flags = torch.zeros(2, num_states, dtype=torch.bool)
        for row, states in enumerate((accepting, dead)):
            for q in states:
                if not 0 <= q < num_states:
                    raise ValueError(f"state {q} in {'accepting' if row == 0 else 'dead'} is outside [0, {num_states})")
                flags[row, q] = True
        return cls(delta, flags[0], flags[1], alphabet)

    # ------------------------------------------------------------------ properties
    @property
    def num_states(self) -> int:
        return self.delta.shape[0]

    @property
    def alphabet_size(self) -> int:
        return self.delta.shape[1]

    @property
    def outputs(self) -> torch.Tensor:
        """Long tensor ``[Q]`` of :class:`Output` values."""
        return self.accepting.long() * int(Output.ACCEPT) + self.dead.long() * int(Output.DEAD)

    # ------------------------------------------------------------------ execution
    def _symbols(self, symbols) -> torch.Tensor:
        symbols = torch.as_tensor(symbols)
        if symbols.is_floating_point() or symbols.dtype == torch.bool:
            raise TypeError(f"symbols must be integer, got dtype {symbols.dtype}")
        symbols = symbols.long()
        if symbols.numel() and (symbols.min() < 0 or symbols.max() >= self.alphabet_size):
            raise ValueError(f"symbols must lie in [0, {self.alphabet_size}), got range "
                             f"[{int(symbols.min())}, {int(symbols.max())}]")
        return symbols

    def step(self, states: torch.Tensor, symbols: torch.Tensor) -> torch.Tensor:
        """Successor states, elementwise over broadcast ``states`` and ``symbols``."""
        states = torch.as_tensor(states).long()
        if states.numel() and (states.min() < 0 or states.max() >= self.num_states):
            raise ValueError(f"states must lie in [0, {self.num_states}), got range "
                             f"[{int(states.min())}, {int(states.max())}]")
        symbols = self._symbols(symbols)
        delta = self.delta.to(states.device)
        return delta[states, symbols.to(states.device)]

    def run(self, sequences, return_all: bool = False) -> torch.Tensor:
        """Run from the initial state.

        ``sequences`` is a long tensor ``[..., T]`` or a list of int sequences (of any lengths).
        Returns the final states ``[...]``, or with ``return_all`` the states after every prefix
        ``[..., T + 1]`` (tensor input only).
        """
        if isinstance(sequences, torch.Tensor):
            symbols = self._symbols(sequences)
            delta = self.delta.to(symbols.device)
            state = torch.zeros(symbols.shape[:-1], dtype=torch.long, device=symbols.device)
            trail = [state]
            for t in range(symbols.shape[-1]):
                state = delta[state, symbols[..., t]]
                trail.append(state)
            return torch.stack(trail, -1) if return_all else state
        if return_all:
            raise TypeError("return_all needs a tensor [..., T] of sequences")
        rows = self.delta.tolist()
        finals = []
        for seq in sequences:
            seq = seq.tolist() if isinstance(seq, torch.Tensor) else list(seq)
            if not all(type(a) is int for a in seq):
                raise TypeError(f"sequences must hold ints, got {seq[:10]}")
            if seq and (min(seq) < 0 or max(seq) >= self.alphabet_size):
                raise ValueError(f"symbols must lie in [0, {self.alphabet_size}), got {min(seq)}..{max(seq)}")
            state = 0
            for symbol in seq:
                state = rows[state][symbol]
            finals.append(state)
        return torch.tensor(finals, dtype=torch.long)

    def output(self, sequences) -> torch.Tensor:
        """:class:`Output` of each sequence (see :meth:`run`)."""
        return self.outputs[self.run(sequences).cpu()]

    def accepts(self, sequences) -> torch.Tensor:
        """Bool tensor: does each sequence end in an accepting state."""
        return self.accepting[self.run(sequences).cpu()]

    # ------------------------------------------------------------------ structure
    def canonical(self) -> "DFA":
        """Renumber states in BFS order from 0 over symbols in alphabet order; drop unreachable.

        Two DFAs with the same reachable structure become equal tensors.
        """
        rows = self.delta.tolist()
        order = {0: 0}
        queue = deque([0])
        while queue:
            q = queue.popleft()
            for target in rows[q]:
                if target not in order:
                    order[target] = len(order)
                    queue.append(target)
        old = torch.tensor(sorted(order, key=order.get), dtype=torch.long)
        new_of_old = torch.full((self.num_states,), -1, dtype=torch.long)
        new_of_old[old] = torch.arange(len(old))
        return DFA(new_of_old[self.delta[old]], self.accepting[old], self.dead[old], self.alphabet)

    def minimize(self) -> "DFA":
        """The minimal equivalent DFA (Moore partition refinement on the three outputs), canonical."""
        dfa = self.canonical()
        rows = dfa.delta.tolist()
        block = dfa.outputs.tolist()
        num_blocks = len(set(block))
        while True:
            signatures: dict[tuple, int] = {}
            refined = []
            for q, row in enumerate(rows):
                signature = (block[q], *(block[t] for t in row))
                refined.append(signatures.setdefault(signature, len(signatures)))
            block = refined
            if len(signatures) == num_blocks:
                break
            num_blocks = len(signatures)
        block_t = torch.tensor(block, dtype=torch.long)
        representative = torch.full((num_blocks,), -1, dtype=torch.long)
        representative[block_t.flip(0)] = torch.arange(dfa.num_states - 1, -1, -1)
        delta = block_t[dfa.delta[representative]]
        return DFA(delta, dfa.accepting[representative], dfa.dead[representative], dfa.alphabet).canonical()

    def relabel(self, alphabet: Sequence[str]) -> "DFA":
        """The same automaton over ``alphabet``, a permutation of :attr:`alphabet`: symbols are
        matched by name, so column ``i`` of the result is this DFA's column for ``alphabet[i]``.

        Raises ``ValueError`` when ``alphabet`` names other symbols.

        Example:
            >>> dfa = DFA.from_transitions(3, ("none", "a", "b"), {(0, 1): 1, (1, 2): 2}, accepting=[2])
            >>> swapped = dfa.relabel(("none", "b", "a"))
            >>> swapped.accepts([[2, 1]]).tolist(), swapped.equivalent(dfa)
            ([True], None)
        """
        alphabet = tuple(alphabet)
        if sorted(alphabet) != sorted(self.alphabet):
            raise ValueError(f"the DFA's symbols {self.alphabet} are not the symbols {alphabet} (matched by name)")
        if alphabet == self.alphabet:
            return self
        columns = torch.tensor([self.alphabet.index(name) for name in alphabet])
        return DFA(self.delta[:, columns], self.accepting, self.dead, alphabet)

    def check_task(self, what: str = "the DFA") -> "DFA":
        """Check that this is a task automaton as the product MDP reads it; return ``self``.

        A task's dead states are absorbing sinks (every symbol leads from a dead state to a dead
        state), its start state 0 is neither dead nor accepting (every episode would end at its
        first step, failed or done) and some accepting state is reachable from it (else no episode
        could ever succeed). Raises ``ValueError`` naming ``what`` and the states at fault.
        """
        if bool(self.dead[0]):
            raise ValueError(f"{what}: the start state 0 is dead, so every episode would end at once")
        if bool(self.accepting[0]):
            raise ValueError(f"{what}: the start state 0 is accepting, so every episode would succeed at once")
        if int(self.distance_to_accept()[0]) < 0:
            raise ValueError(f"{what}: no accepting state is reachable from the start state 0 "
                             f"(accepting: {self.accepting.nonzero().flatten().tolist()}), so no episode could "
                             "ever succeed")
        leaving = [q for q in self.dead.nonzero().flatten().tolist() if not bool(self.dead[self.delta[q]].all())]
        if leaving:
            raise ValueError(f"{what}: dead states {leaving} are not sinks (a symbol leads out of them); a task "
                             "automaton's dead states are absorbing")
        return self

    def equivalent(self, other: "DFA") -> list[int] | None:
        """``None`` if both automata give every sequence the same :class:`Output`, else a
        shortest (then lexicographically least) sequence on which they differ.

        Symbols are matched by name: ``other`` is read through :meth:`relabel` onto this DFA's
        alphabet, and the counterexample is in this DFA's symbol indices. Automata over other
        symbol names raise ``ValueError``.
        """
        if not isinstance(other, DFA):
            raise TypeError(f"other must be a DFA, got {type(other).__name__}")
        if other.alphabet_size != self.alphabet_size:
            raise ValueError(f"alphabet sizes differ: {self.alphabet_size} vs {other.alphabet_size}")
        other = other.relabel(self.alphabet)
        rows_a, rows_b = self.delta.tolist(), other.delta.tolist()
        out_a, out_b = self.outputs.tolist(), other.outputs.tolist()
        parent: dict[tuple[int, int], tuple[tuple[int, int], int] | None] = {(0, 0): None}
        queue = deque([(0, 0)])
        while queue:
            pair = queue.popleft()
            if out_a[pair[0]] != out_b[pair[1]]:
                word = []
                while parent[pair] is not None:
                    pair, symbol = parent[pair]
                    word.append(symbol)
                return word[::-1]
            for symbol in range(self.alphabet_size):
                succ = (rows_a[pair[0]][symbol], rows_b[pair[1]][symbol])
                if succ not in parent:
                    parent[succ] = (pair, symbol)
                    queue.append(succ)
        return None

    def difference(self, other: "DFA") -> str | None:
        """``None`` if ``other == self``, else what differs, in words, this DFA's value first: the
        symbols, the number of states, the accepting or dead states or the first transition (in
        state, then symbol order), and a shortest sequence on which their outputs differ (or that
        there is none: the same automaton numbered otherwise).

        Example:
            >>> a = DFA.from_transitions(3, ("none", "a"), {(0, 1): 1, (1, 1): 2}, accepting=[2])
            >>> b = DFA.from_transitions(3, ("none", "a"), {(0, 1): 2, (2, 1): 1}, accepting=[1])
            >>> a.difference(b)
            'accepting states [2] vs [1]; δ(0, a) = 1 vs 2; both give every sequence the same output'
            >>> a.difference(DFA.from_transitions(2, ("none", "a"), {(0, 1): 1}, accepting=[1]))
            "3 states vs 2; they differ on ['a']"
        """
        if not isinstance(other, DFA):
            raise TypeError(f"other must be a DFA, got {type(other).__name__}")
        if self == other:
            return None
        if sorted(self.alphabet) != sorted(other.alphabet):
            return f"symbols {self.alphabet} vs {other.alphabet}"
        parts = [] if other.alphabet == self.alphabet else [f"symbols in the order {self.alphabet} vs {other.alphabet}"]
        other = other.relabel(self.alphabet)
        if other.num_states != self.num_states:
            parts.append(f"{self.num_states} states vs {other.num_states}")
        else:
            for name in ("accepting", "dead"):
                mine, theirs = getattr(self, name), getattr(other, name)
                if not torch.equal(mine, theirs):
                    parts.append(f"{name} states {mine.nonzero().flatten().tolist()} vs "
                                 f"{theirs.nonzero().flatten().tolist()}")
            moved = (self.delta != other.delta).nonzero()
            if len(moved):
                q, a = moved[0].tolist()
                parts.append(f"δ({q}, {self.alphabet[a]}) = {int(self.delta[q, a])} vs {int(other.delta[q, a])}")
        word = self.equivalent(other)
        parts.append("both give every sequence the same output" if word is None
                     else f"they differ on {[self.alphabet[a] for a in word]}")
        return "; ".join(parts)

    def distance_to_accept(self) -> torch.Tensor:
        """Long tensor ``[Q]``: fewest symbols from each state to an accepting state, ``-1`` if
        none is reachable (dead states, for instance). Used by potential-based reward shaping."""
        rows = self.delta.tolist()
        predecessors: list[set[int]] = [set() for _ in rows]
        for q, row in enumerate(rows):
            for target in row:
                predecessors[target].add(q)
        dist = [-1] * self.num_states
        queue = deque(q for q in range(self.num_states) if self.accepting[q])
        for q in queue:
            dist[q] = 0
        while queue:
            q = queue.popleft()
            for p in sorted(predecessors[q]):
                if dist[p] < 0:
                    dist[p] = dist[q] + 1
                    queue.append(p)
        return torch.tensor(dist, dtype=torch.long)

    # ------------------------------------------------------------------ comparison
    def __eq__(self, other: object) -> bool:
        if not isinstance(other, DFA):
            return NotImplemented
        return (self.alphabet == other.alphabet and self.delta.shape == other.delta.shape
                and bool((self.delta == other.delta).all()) and bool((self.accepting == other.accepting).all())
                and bool((self.dead == other.dead).all()))

    __hash__ = None  # mutable tensors inside

    def __repr__(self) -> str:
        return (f"DFA(states={self.num_states}, alphabet={self.alphabet}, "
                f"accepting={self.accepting.nonzero().flatten().tolist()}, "
                f"dead={self.dead.nonzero().flatten().tolist()})")

    # ------------------------------------------------------------------ serialization
    def to_dict(self) -> dict:
        return {
            "format": JSON_FORMAT,
            "version": JSON_VERSION,
            "alphabet": list(self.alphabet),
            "delta": self.delta.tolist(),
            "accepting": self.accepting.nonzero().flatten().tolist(),
            "dead": self.dead.nonzero().flatten().tolist(),
        }

    @classmethod
    def from_dict(cls, data: dict) -> "DFA":
        """Inverse of :meth:`to_dict`; a malformed document raises ``ValueError`` naming the field."""
        if not isinstance(data, dict):
            raise ValueError(f"DFA document must be a JSON object, got {type(data).__name__}")
        if data.get("format") != JSON_FORMAT:
            raise ValueError(f"field 'format' must be {JSON_FORMAT!r}, got {data.get('format')!r}")
        if data.get("version") != JSON_VERSION:
            raise ValueError(f"field 'version' must be {JSON_VERSION}, got {data.get('version')!r}")
        for field in ("alphabet", "delta", "accepting", "dead"):
            if field not in data:
                raise ValueError(f"field {field!r} is missing")
        alphabet, delta = data["alphabet"], data["delta"]
        if not isinstance(alphabet, list) or not alphabet or not all(isinstance(a, str) for a in alphabet):
            raise ValueError("field 'alphabet' must be a non-empty list of strings")
        if isinstance(delta, list) and len(delta) * len(alphabet) > MAX_TRANSITIONS:
            raise ValueError(f"field 'delta' has {len(delta):,} states × {len(alphabet)} symbols = "
                             f"{len(delta) * len(alphabet):,} transitions, more than MAX_TRANSITIONS="
                             f"{MAX_TRANSITIONS:,} (a task automaton has a few states)")
        if (not isinstance(delta, list) or not delta
                or not all(isinstance(row, list) and len(row) == len(alphabet) for row in delta)
                or not all(type(t) is int and 0 <= t < len(delta) for row in delta for t in row)):
            raise ValueError(f"field 'delta' must be a list of rows of {len(alphabet)} state indices "
                             f"in [0, {len(delta)})")
        flags = {}
        for field in ("accepting", "dead"):
            states = data[field]
            if not isinstance(states, list) or not all(type(q) is int and 0 <= q < len(delta) for q in states):
                raise ValueError(f"field {field!r} must be a list of state indices in [0, {len(delta)})")
            flags[field] = states
        if set(flags["accepting"]) & set(flags["dead"]):
            raise ValueError("fields 'accepting' and 'dead' share states")
        accepting = torch.zeros(len(delta), dtype=torch.bool)
        accepting[flags["accepting"]] = True
        dead = torch.zeros(len(delta), dtype=torch.bool)
        dead[flags["dead"]] = True
        return cls(torch.tensor(delta, dtype=torch.long), accepting, dead, alphabet)

    def to_json(self) -> str:
        return json.dumps(self.to_dict(), indent=1)

    @classmethod
    def from_json(cls, text: str) -> "DFA":
        return cls.from_dict(json_loads_safe(text, "DFA document"))

    def save(self, path: str | os.PathLike) -> None:
        """Write JSON atomically (a crash never leaves a half-written file)."""
        write_atomic(Path(path), self.to_json().encode())

    @classmethod
    def load(cls, path: str | os.PathLike) -> "DFA":
        """Read a file written by :meth:`save`; a missing, unreadable or malformed file raises
        ``ValueError`` naming ``path`` (a file too large to be a DFA of :data:`MAX_TRANSITIONS`
        transitions is refused before it is read)."""
        # indent=1 JSON: at most ~12 bytes per transition (an index, its line and indent)
        data = json_load_safe(path, "DFA file", max_bytes=16 * MAX_TRANSITIONS + 4096)
        try:
            return cls.from_dict(data)
        except ValueError as err:
            raise ValueError(f"DFA file {os.fspath(path)!r}: {err}") from err

    # ------------------------------------------------------------------ drawing
    def to_dot(self) -> str:
        """Graphviz DOT text; parallel edges are merged into one edge with all their symbols."""
        lines = ["digraph DFA {", "  rankdir=LR;", '  start [shape=point];', "  start -> 0;"]
        for q in range(self.num_states):
            shape = "doublecircle" if self.accepting[q] else "circle"
            style = ', style=filled, fillcolor="#f4a6a6"' if self.dead[q] else ""
            lines.append(f"  {q} [shape={shape}{style}];")
        for (q, target), symbols in self._edges().items():
            label = ",".join(self.alphabet[a] for a in symbols).replace('"', r"\"")
            lines.append(f'  {q} -> {target} [label="{label}"];')
        lines.append("}")
        return "\n".join(lines) + "\n"

    def _edges(self) -> dict[tuple[int, int], list[int]]:
        edges: dict[tuple[int, int], list[int]] = {}
        for q, row in enumerate(self.delta.tolist()):
            for symbol, target in enumerate(row):
                edges.setdefault((q, target), []).append(symbol)
        return edges

    def draw(self, path: str | os.PathLike, hide_self_loops: bool = True) -> None:
        """Render the automaton to a PNG with matplotlib (no Graphviz binary needed).

        States are laid out in columns by BFS depth; accepting states have a double ring, dead
        states are red. Self-loops are hidden by default (every state loops on "none").
        """
        from torchrl_automaton.automata.drawing import draw_dfa

        draw_dfa(self, Path(path), hide_self_loops=hide_self_loops)

    # ------------------------------------------------------------------ AALpy
    def to_aalpy(self):
        """AALpy ``Dfa`` with the same language of accepted sequences (dead states become
        ordinary rejecting states: AALpy's DFA has two outputs)."""
        from aalpy.automata import Dfa, DfaState

        states = [DfaState(f"q{q}", is_accepting=bool(self.accepting[q])) for q in range(self.num_states)]
        for q, row in enumerate(self.delta.tolist()):
            for symbol, target in enumerate(row):
                states[q].transitions[symbol] = states[target]
        return Dfa(states[0], states)

    @classmethod
    def from_aalpy(cls, automaton, alphabet: Sequence[str] | None = None) -> "DFA":
        """From an AALpy ``Dfa`` whose inputs are the ints ``0..Σ-1``; missing transitions
        become self-loops, states unreachable from the initial one are dropped."""
        states = list(automaton.states)
        index = {id(s): i for i, s in enumerate(states)}
        initial = index[id(automaton.initial_state)]
        states[0], states[initial] = states[initial], states[0]
        index = {id(s): i for i, s in enumerate(states)}
        symbols = sorted({a for s in states for a in s.transitions})
        if any(not isinstance(a, int) or a < 0 for a in symbols):
            raise ValueError(f"AALpy automaton inputs must be non-negative ints, got {symbols}")
        size = len(alphabet) if alphabet is not None else (max(symbols) + 1 if symbols else 1)
        transitions = {(index[id(s)], a): index[id(t)] for s in states for a, t in s.transitions.items()}
        accepting = [i for i, s in enumerate(states) if s.is_accepting]
        return cls.from_transitions(len(states), alphabet or size, transitions, accepting).canonical()

