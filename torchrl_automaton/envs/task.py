"""Task logic as a lookup table, built from a readable inventory rule.

A domain writes its task the way one would explain it ("the chest gives the sword if the key
is held"): a function from an inventory and an event name to the next inventory and an
outcome. :meth:`TaskTable.from_rule` enumerates the inventories reachable from the initial
one and tabulates the rule, so that the batched envs update task progress with one gather
per step instead of Python logic. The table is not minimised: its states are inventories,
which is what ``task_flags`` reports. The ground-truth automaton each domain exposes through
``task_dfa()`` is written by hand, separately, and the tests check the two agree.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass
from enum import IntEnum
from typing import Callable, Hashable, Sequence

import torch

from torchrl_automaton.automata import DFA

__all__ = ["Outcome", "TaskTable"]


class Outcome(IntEnum):
    """What an event did to the task.

    Example:
        >>> from torchrl_automaton.envs.task import Outcome
        >>> int(Outcome.SUCCESS), Outcome(2).name
        (1, 'FAILURE')
    """

    RUNNING = 0
    SUCCESS = 1
    FAILURE = 2


Rule = Callable[[Hashable, str], "tuple[Hashable, Outcome]"]


@dataclass(frozen=True, eq=False)
class TaskTable:
    """The tabulated task: ``next_state[q, σ]``, terminal masks and progress flags.

    State 0 is the initial inventory. Success and failure states are absorbing: once an
    episode has ended, no event changes its outcome.

    Attributes:
        alphabet: event names, index 0 = ``"none"``.
        next_state: long ``[Q, Σ]``.
        success: bool ``[Q]``, reaching such a state completes the task.
        failure: bool ``[Q]``, reaching such a state fails the task.
        flags: bool ``[Q, k]``, the ground-truth progress bits of each state.
        flag_names: ``k`` names, one per progress bit.

    Example:
        >>> from torchrl_automaton.envs.task import Outcome, TaskTable
        >>> def rule(has_key, event):
        ...     if event == "key":
        ...         return True, Outcome.RUNNING
        ...     if event == "door":
        ...         return has_key, Outcome.SUCCESS if has_key else Outcome.RUNNING
        ...     return has_key, Outcome.RUNNING
        >>> table = TaskTable.from_rule(("none", "key", "door"), False, rule,
        ...                             flags=lambda k: (k,), flag_names=("key",))
        >>> table.num_states, table.next_state[0].tolist()
        (3, [0, 1, 0])
        >>> table.success.tolist()
        [False, False, True]
    """

    alphabet: tuple[str, ...]
    next_state: torch.Tensor
    success: torch.Tensor
    failure: torch.Tensor
    flags: torch.Tensor
    flag_names: tuple[str, ...]

    @classmethod
    def from_rule(
        cls,
        alphabet: Sequence[str],
        initial: Hashable,
        rule: Rule,
        flags: Callable[[Hashable], Sequence[bool]],
        flag_names: Sequence[str],
    ) -> "TaskTable":
        """Enumerate the inventories reachable from ``initial`` under ``rule`` (BFS order).

        ``rule(inventory, event)`` returns ``(next_inventory, outcome)``; it is never called on
        ``"none"``, which leaves every state unchanged by construction (DESIGN: symbol 0 is a
        self-loop). ``flags(inventory)`` gives the progress bits reported in ``task_flags``.
        """
        alphabet = tuple(alphabet)
        if not alphabet or alphabet[0] != "none":
            raise ValueError(f"alphabet must start with 'none', got {alphabet}")
        index: dict[tuple[Hashable, Outcome], int] = {(initial, Outcome.RUNNING): 0}
        order = [(initial, Outcome.RUNNING)]
        rows: list[list[int]] = []
        queue = deque([0])
        while queue:
            q = queue.popleft()
            inventory, outcome = order[q]
            row = [q] * len(alphabet)
            if outcome is Outcome.RUNNING:
                for sym, name in enumerate(alphabet[1:], start=1):
                    nxt_inv, nxt_out = rule(inventory, name)
                    key = (nxt_inv, Outcome(nxt_out))
                    if key not in index:
                        index[key] = len(order)
                        order.append(key)
                        queue.append(index[key])
                    row[sym] = index[key]
            rows.append(row)
        # BFS appends rows in state order, so rows[q] belongs to state q.
        next_state = torch.tensor(rows, dtype=torch.long)
        outcomes = torch.tensor([int(o) for _, o in order])
        flag_rows = [tuple(bool(b) for b in flags(inv)) for inv, _ in order]
        if any(len(r) != len(flag_names) for r in flag_rows):
            raise ValueError(f"flags() must return {len(flag_names)} bits, one per flag name")
        return cls(
            alphabet=alphabet,
            next_state=next_state,
            success=outcomes == int(Outcome.SUCCESS),
            failure=outcomes == int(Outcome.FAILURE),
            flags=torch.tensor(flag_rows, dtype=torch.bool).reshape(len(order), len(flag_names)),
            flag_names=tuple(flag_names),
        )

    @property
    def num_states(self) -> int:
        """Number of tabulated task states."""
        return self.next_state.shape[0]

    def as_dfa(self) -> DFA:
        """The table read as an automaton (not minimised; the env's own view of the task)."""
        return DFA(self.next_state.clone(), self.success.clone(), self.failure.clone(), self.alphabet)
