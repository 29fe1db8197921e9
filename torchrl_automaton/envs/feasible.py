"""Where two task automata differ on a label sequence a grid env can produce.

``DFA.equivalent`` compares two automata on every sequence over the alphabet; a learned DFA can
differ from the task's only on sequences no episode can emit (a symbol that cannot follow
another on the map, or anything after the episode ended), and such a difference changes nothing
the agent can meet. :func:`feasible_counterexample` searches the product of the map's moves with
both automata instead.

The feasibility model is the grid env's own, exactly: an episode starts at the map's start
cell, each step moves by one of the four actions through :attr:`GridDynamics.next_cell` and
emits :attr:`GridDynamics.move_label` (0, "nothing happened", moves neither automaton, as the
traces drop it), ends when the task automaton reaches an accepting or dead state, and lasts at
most the env's ``time_limit`` steps. A breadth-first search over (cell, state of one DFA, state
of the other) gives the fewest steps to each triple, so a difference reachable within the time
limit is found, and the shortest such sequence is returned.
"""

from __future__ import annotations

from collections import deque
from typing import Any

from torchrl_automaton.automata import DFA, Output

__all__ = ["feasible_counterexample", "feasible_difference"]


def feasible_counterexample(env, dfa: DFA, truth: DFA | None = None) -> list[int] | None:
    """The shortest label sequence (symbol 0 dropped) that ``env`` can emit in one episode and
    on which ``dfa`` and ``truth`` (default: ``env.task_dfa()``) give different outputs, or
    ``None`` where they agree on all of them. ``env`` is a grid env (one with
    ``dynamics.next_cell``); episodes end when ``truth`` does (accept or dead).

    Example:
        >>> from torchrl_automaton.envs import make_env
        >>> from torchrl_automaton.envs.feasible import feasible_counterexample
        >>> env = make_env("dungeon_quest")
        >>> feasible_counterexample(env, env.task_dfa()) is None
        True
    """
    dynamics = getattr(env, "dynamics", None)
    if not hasattr(dynamics, "next_cell") or not hasattr(dynamics, "move_label"):
        raise TypeError(f"env must be a grid env (its dynamics with next_cell and move_label tables), got "
                        f"{type(env).__name__}")
    truth = env.task_dfa() if truth is None else truth
    for name, automaton in (("dfa", dfa), ("truth", truth)):
        if not isinstance(automaton, DFA):
            raise TypeError(f"{name} must be a DFA, got {type(automaton).__name__}")
        if automaton.alphabet_size != len(env.alphabet):
            raise ValueError(f"{name} has {automaton.alphabet_size} symbols, env {len(env.alphabet)} "
                             f"({env.alphabet})")
    moves, labels = dynamics.next_cell.tolist(), dynamics.move_label.tolist()
    delta, outputs = dfa.delta.tolist(), dfa.outputs.tolist()
    true_delta, true_outputs = truth.delta.tolist(), truth.outputs.tolist()
    neutral = int(Output.NEUTRAL)
    start = (int(dynamics.start), 0, 0)
    parent: dict[tuple[int, int, int], tuple[tuple[int, int, int], int] | None] = {start: None}
    queue = deque([(start, 0)])
    while queue:
        node, steps = queue.popleft()
        cell, q, p = node
        if outputs[q] != true_outputs[p]:
            word = []
            while parent[node] is not None:
                node, symbol = parent[node]
                if symbol:
                    word.append(symbol)
            return word[::-1]
        if true_outputs[p] != neutral or steps == env.time_limit:  # the episode is over
            continue
        for target, symbol in zip(moves[cell], labels[cell]):
            nxt = (target, delta[q][symbol], true_delta[p][symbol]) if symbol else (target, q, p)
            if nxt not in parent:
                parent[nxt] = (node, symbol)
                queue.append((nxt, steps + 1))
    return None


def feasible_difference(env, learned: DFA, truth: DFA | None) -> dict[str, Any]:
    """Whether ``learned`` and ``truth`` differ on a label sequence ``env`` can produce in an
    episode: ``{"equivalent_on_feasible": bool | None, "feasible_counterexample": list | None}``.
    A grid env's move table decides (:func:`feasible_counterexample`); elsewhere it is not
    known (``None``), unless the two agree on every sequence; ``truth=None``: nothing to compare.

    Example:
        >>> from torchrl_automaton.envs import make_env
        >>> env = make_env("dungeon_quest")
        >>> feasible_difference(env, env.task_dfa(), env.task_dfa())
        {'equivalent_on_feasible': True, 'feasible_counterexample': None}
    """
    if truth is None:
        return {"equivalent_on_feasible": None, "feasible_counterexample": None}
    if learned.equivalent(truth) is None:
        return {"equivalent_on_feasible": True, "feasible_counterexample": None}
    if not hasattr(getattr(env, "dynamics", None), "next_cell"):
        return {"equivalent_on_feasible": None, "feasible_counterexample": None}
    feasible = feasible_counterexample(env, learned, truth)
    return {"equivalent_on_feasible": feasible is None, "feasible_counterexample": feasible}
