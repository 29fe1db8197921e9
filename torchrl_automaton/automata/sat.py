"""The smallest DFA consistent with a labelled sample, by SAT (Heule & Verwer, 2010), for
three-output automata.

State merging (:func:`~torchrl_automaton.automata.rpni.rpni`, :func:`~torchrl_automaton.
automata.edsm.edsm`) commits to one merge at a time, so a sparse sample leads it into a larger
or a wrong automaton. This learner asks a SAT solver instead whether the prefix tree's nodes can
be coloured with ``n`` colours (the states) so that every tree edge ``v -a-> w`` becomes one
transition ``colour(v) -a-> colour(w)`` and no colour holds two outputs, for ``n = m, m + 1,
...``: the first ``n`` that is satisfiable is the size of the smallest consistent DFA. Among the
colourings with that ``n`` it then keeps one whose automaton has the fewest transitions that
leave their state (a linear search down a totalizer over the self-loops): a task automaton
moves on the few events that matter in each state and keeps its state on the rest. Both
preferences are needed on the grid tasks: smallest alone often picks a wrong automaton of the
task's size (seeds 0–9 identified, smallest alone → with the tie-break: Building Bridge at 25
episodes 2 → 9, Dungeon Quest at 250 2 → 10, OfficeWorld at 250 0 → 10, Blind Craftsman at 50
4 → 10), and with both the learner identifies every task from 1/5 or less of the episodes RPNI
needs (``docs/RESULTS.md``, identification curves).

The encoding (Heule & Verwer's, with a third output): ``x[v, i]`` node ``v`` has colour ``i``
(exactly one per node); ``y[a, i, j]`` colour ``i`` goes to ``j`` on ``a`` (at most one ``j``);
``z[i, o]`` colour ``i`` has output ``o`` (at most one ``o``); per tree edge and colour pair
``x[v, i] ∧ x[w, j] → y[a, i, j]``; per labelled node ``x[v, i] → z[i, o(v)]``. Symmetry
breaking: a clique of nodes that pairwise differ (some suffix gives them different outputs) is
grown greedily (:func:`conflict_clique`) and its ``k``-th node fixed to colour ``k``, and the
remaining colours, interchangeable, appear in order of their first node (value precedence);
``m`` is the clique's size.

The automaton is read off the coloured tree: a transition no tree edge uses is a self-loop and
a colour no labelled node holds is NEUTRAL (as :func:`rpni` completes), then minimized and
numbered canonically. The tree's nodes are numbered in shortlex order before encoding, so the
formula, and hence the result, depends only on the set of labelled prefixes: shuffled or
duplicated samples give the identical DFA.

Each solver call may spend ``conflict_budget`` conflicts (a count, not a time, so a run is
reproducible). A size whose call runs out counts as unsatisfiable and the search goes on at
``n + 1``; RPNI's automaton, consistent and so an upper bound on the size, is returned only
where every call up to its size ran out. A tie-break call that runs out ends the tie-break at
the best colouring so far. Either way the result is consistent, but not proven smallest.

Exactness: on a sample that contains :func:`~torchrl_automaton.automata.samples.
characteristic_sample` of a minimal ``n``-state target, every consistent DFA has at least ``n``
states (the short prefixes are pairwise separated) and the only ``n``-state one is the target
(each kernel word is separated from every short prefix but its own state's), so the result is
the target. Tested on random targets by hypothesis (``tests/test_sat_dfa.py``).

Needs the ``python-sat`` package (a dependency of this project).
"""

from __future__ import annotations

from typing import Iterable, Sequence

import numpy as np
import torch

from torchrl_automaton.automata.dfa import DFA, Output
from torchrl_automaton.automata.rpni import _check_alphabet, rpni, tree_arrays

__all__ = ["sat_dfa", "SOLVERS"]

UNKNOWN = -1
#: the pysat solvers :func:`sat_dfa` takes; all support a conflict budget
SOLVERS: tuple[str, ...] = ("minisat22", "glucose4", "cadical153")
DEFAULT_BUDGET = 1_000_000
#: the shortlex-first nodes among which :func:`conflict_clique` looks
CANDIDATES = 300


def _solver_module():
    try:
        from pysat.solvers import Solver
    except ImportError as err:  # pragma: no cover - exercised where python-sat is absent
        raise ImportError("automaton.learner=sat needs the python-sat package: pip install python-sat") from err
    return Solver


def shortlex_tree(child: np.ndarray, output: np.ndarray, size: int) -> tuple[list[list[int]], list[int]]:
    """The prefix tree renumbered breadth first, children in symbol order (its nodes in shortlex
    order of their prefixes): ``rows[v][a]`` the child of ``v`` on ``a`` or -1, ``outputs[v]``."""
    slots = child.reshape(-1, size).tolist()
    out = output.tolist()
    order, new = [0], {0: 0}
    rows: list[list[int]] = []
    for old in order:
        row = []
        for c in slots[old]:
            if c >= 0:
                new[c] = len(order)
                order.append(c)
            row.append(new[c] if c >= 0 else -1)
        rows.append(row)
    return rows, [out[old] for old in order]


def _differ(rows: list[list[int]], outputs: list[int], u: int, v: int) -> bool:
    """Whether some suffix leads ``u`` and ``v`` to labelled nodes of different outputs."""
    stack = [(u, v)]
    while stack:
        p, q = stack.pop()
        op, oq = outputs[p], outputs[q]
        if op != UNKNOWN and oq != UNKNOWN and op != oq:
            return True
        for cp, cq in zip(rows[p], rows[q]):
            if cp >= 0 and cq >= 0:
                stack.append((cp, cq))
    return False


def conflict_clique(rows: list[list[int]], outputs: list[int], limit: int, candidates: int = CANDIDATES) -> list[int]:
    """A set of nodes that pairwise differ (at most ``limit``), so every consistent DFA gives them
    different states: among the first ``candidates`` nodes in shortlex order (the shallow ones,
    whose subtrees hold the most evidence), a greedy clique of the conflict graph from every
    start node (next the candidate with the most neighbours among those left, the first on a
    tie), the largest kept (the first on a tie), in shortlex order."""
    pool = range(min(candidates, len(rows)))
    neighbours = {v: set() for v in pool}
    for v in pool:
        for u in range(v):
            if _differ(rows, outputs, u, v):
                neighbours[u].add(v)
                neighbours[v].add(u)
    best: list[int] = []
    for start in pool:
        clique, left = [start], set(neighbours[start])
        while left and len(clique) < limit:
            pick = max(sorted(left), key=lambda c: len(neighbours[c] & left))
            clique.append(pick)
            left &= neighbours[pick]
        if len(clique) > len(best):
            best = sorted(clique)
            if len(best) == limit:
                break
    return best


class _Formula:
    """The colouring formula of the tree with ``n`` colours in one incremental solver."""

    def __init__(self, rows, outputs, size: int, clique: list[int], n: int, solver_name: str):
        self.nodes, self.size, self.n = len(rows), size, n
        self.y0 = 1 + self.nodes * n
        self.z0 = self.y0 + size * n * n
        self.u0 = self.z0 + 3 * n
        self.top = self.u0 + self.nodes * n  # the last variable
        self.solver = _solver_module()(name=solver_name)
        x, y, z, add = self.x, self.y, self.z, self.solver.add_clause
        for k, v in enumerate(clique):
            add([x(v, k)])
        for v in range(self.nodes):
            add([x(v, i) for i in range(n)])
            for i in range(n):
                for j in range(i + 1, n):
                    add([-x(v, i), -x(v, j)])
            o = outputs[v]
            if o != UNKNOWN:
                for i in range(n):
                    add([-x(v, i), z(i, o)])
            for a, w in enumerate(rows[v]):
                if w >= 0:
                    for i in range(n):
                        for j in range(n):
                            add([-x(v, i), -x(w, j), y(a, i, j)])
        for i in range(n):
            for a in range(size):
                for j in range(n):
                    for k in range(j + 1, n):
                        add([-y(a, i, j), -y(a, i, k)])
            for o in range(3):
                for p in range(o + 1, 3):
                    add([-z(i, o), -z(i, p)])
        # The colours past the clique's are interchangeable: colour k + 1 only on a node after
        # the first of colour k (value precedence; u[v, k]: colour k on some node up to v).
        u = self.u
        for k in range(len(clique), n - 1):
            for v in range(self.nodes):
                add([-x(v, k), u(v, k)])
                add([-u(v, k), x(v, k)] + ([u(v - 1, k)] if v > 0 else []))
                if v > 0:
                    add([-u(v - 1, k), u(v, k)])
                add([-x(v, k + 1)] + ([u(v - 1, k)] if v > 0 else []))

    def x(self, v, i):
        return 1 + v * self.n + i

    def y(self, a, i, j):
        return self.y0 + (a * self.n + i) * self.n + j

    def z(self, i, o):
        return self.z0 + i * 3 + o

    def u(self, v, k):
        return self.u0 + v * self.n + k

    def solve(self, budget: int, assumptions=()) -> list[int] | None:
        """A colouring (a list per node), or ``None`` if unsatisfiable or out of ``budget``."""
        self.solver.conf_budget(budget)
        if not self.solver.solve_limited(assumptions=list(assumptions)):  # False, or None: out of budget
            return None
        model = self.solver.get_model()
        return [next(i for i in range(self.n) if model[self.x(v, i) - 1] > 0) for v in range(self.nodes)]

    def fewest_moves(self, colour: list[int], rows, budget: int) -> list[int]:
        """Among the colourings, one whose automaton has the fewest transitions that leave their
        state (linear search down a totalizer over the self-loops ``y[a, i, i]``), starting from
        ``colour``; a call out of ``budget`` ends the search at the best so far."""
        from pysat.card import ITotalizer

        loops = [self.y(a, i, i) for i in range(self.n) for a in range(self.size)]
        leaving = ITotalizer(lits=[-lit for lit in loops], ubound=len(loops), top_id=self.top)
        self.solver.append_formula(leaving.cnf.clauses)
        moves = _moves(rows, colour)
        while moves > 0:
            better = self.solve(budget, assumptions=[-leaving.rhs[moves - 1]])
            if better is None:
                break
            colour, moves = better, _moves(rows, better)
        leaving.delete()
        return colour

    def close(self) -> None:
        self.solver.delete()


def _moves(rows, colour: list[int]) -> int:
    """The transitions a colouring's tree edges use that leave their state."""
    return len({(colour[v], a) for v, row in enumerate(rows) for a, w in enumerate(row)
                if w >= 0 and colour[w] != colour[v]})


def _coloured_dfa(rows, outputs, size: int, colour: list[int], n: int, alphabet) -> DFA:
    root = colour[0]  # the start state must be state 0: swap the root's colour with colour 0
    colour = [0 if c == root else root if c == 0 else c for c in colour]
    delta = [[i] * size for i in range(n)]
    out = [int(Output.NEUTRAL)] * n
    for v, row in enumerate(rows):
        if outputs[v] != UNKNOWN:
            out[colour[v]] = outputs[v]
        for a, w in enumerate(row):
            if w >= 0:
                delta[colour[v]][a] = colour[w]
    # minimize() drops the colours no path from the root reaches and numbers the rest canonically
    outputs_t = torch.tensor(out, dtype=torch.long)
    dfa = DFA(torch.tensor(delta, dtype=torch.long), outputs_t == int(Output.ACCEPT),
              outputs_t == int(Output.DEAD), tuple(alphabet) if alphabet is not None else None)
    return dfa.minimize()


def sat_dfa(
    samples: Iterable[tuple[Sequence[int] | torch.Tensor, object]],
    alphabet_size: int | None = None,
    alphabet: Sequence[str] | None = None,
    *,
    solver: str = "minisat22",
    conflict_budget: int = DEFAULT_BUDGET,
) -> DFA:
    """Learn the smallest DFA consistent with labelled sequences (SAT, Heule & Verwer 2010).

    Takes the samples :func:`~torchrl_automaton.automata.rpni.rpni` takes (the same checks and
    errors, ``alphabet_size``, ``alphabet``) and returns a DFA consistent with every labelled
    prefix with as few states as any consistent DFA (within ``conflict_budget`` conflicts per
    solver call: the module docstring says what happens beyond it). ``solver`` is one of
    :data:`SOLVERS`.

    Example:
        >>> from torchrl_automaton.automata import Output
        >>> from torchrl_automaton.automata.sat import sat_dfa
        >>> N, A, D = Output.NEUTRAL, Output.ACCEPT, Output.DEAD
        >>> samples = [([1, 2], [N, N, A]), ([2], [N, D]), ([1, 1, 2], [N, N, N, A])]
        >>> dfa = sat_dfa(samples, alphabet_size=3)
        >>> dfa.num_states, dfa.accepts([[1, 2], [1, 1, 1, 2]]).tolist(), dfa.output([[2]]).tolist()
        (4, [True, True], [2])
    """
    if solver not in SOLVERS:
        raise ValueError(f"solver must be one of {SOLVERS}, got {solver!r}")
    if type(conflict_budget) is not int or conflict_budget < 1:
        raise ValueError(f"conflict_budget must be a positive int, got {conflict_budget!r}")
    samples = samples if isinstance(samples, (list, tuple)) else list(samples)
    child, output, size = tree_arrays(samples, alphabet_size)
    _check_alphabet(alphabet, size)
    upper = rpni(samples, alphabet_size=size, alphabet=alphabet)
    rows, outputs = shortlex_tree(child, output, size)
    clique = conflict_clique(rows, outputs, limit=upper.num_states)
    for n in range(max(len(clique), 1), upper.num_states + 1):  # at RPNI's size a colouring exists
        formula = _Formula(rows, outputs, size, clique, n, solver)
        try:
            colour = formula.solve(conflict_budget)
            if colour is not None:
                colour = formula.fewest_moves(colour, rows, conflict_budget)
                return _coloured_dfa(rows, outputs, size, colour, n, alphabet)
        finally:
            formula.close()
    return upper
