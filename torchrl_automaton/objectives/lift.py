"""The lifted start: a tabular student begins from the teacher's table through φ_s.

``Q_S[s, ω, a] = Q_T[φ_s(s), ω, a]`` for every student position ``s``. It carries what
``Q_avg`` averages away (where the next subgoal is inside each ω). For tabular Q-learning it is
equivalent to potential-based advice with ``Φ = V_T`` (Wiewiora 2003), so the two are not
combined: that would count the prior twice.
"""

from __future__ import annotations

from collections.abc import Callable

import torch

__all__ = ["lift_teacher_table"]


def lift_teacher_table(table: torch.Tensor | torch.nn.Module, teacher_table: torch.Tensor,
                       abstraction: Callable[[torch.Tensor], torch.Tensor]) -> torch.Tensor:
    """Set a tabular student ``Q[s, ω, a]`` to ``Q_T[φ_s(s), ω, a]`` in place and return it.

    Args:
        table: the student's float ``[P, Q, A]`` over (position, ω, action), or a module holding
            it as ``.table`` (the trainers' ``TabularQ`` over ``(position, automaton_state)``).
        teacher_table: the teacher's ``[S_abs, Q, A]`` (same ω and actions: a grid student and
            its coarsened surrogate share the four moves).
        abstraction: φ_s, long positions ``[P]`` → abstract states in ``[0, S_abs)`` (e.g.
            :class:`~torchrl_automaton.surrogate.GridCoarsening`).

    Example:
        >>> import torch
        >>> from torchrl_automaton.surrogate import GridCoarsening
        >>> teacher = torch.arange(4.0).view(4, 1, 1)            # 2×2 abstract cells, one ω, one action
        >>> lift_teacher_table(torch.zeros(16, 1, 1), teacher, GridCoarsening((4, 4), 2)).view(4, 4).tolist()
        [[0.0, 0.0, 1.0, 1.0], [0.0, 0.0, 1.0, 1.0], [2.0, 2.0, 3.0, 3.0], [2.0, 2.0, 3.0, 3.0]]
    """
    if isinstance(table, torch.nn.Module):
        table = getattr(table, "table", None)
    for name, value in (("table", table), ("teacher_table", teacher_table)):
        if not isinstance(value, torch.Tensor) or not value.dtype.is_floating_point or value.ndim != 3:
            raise TypeError(f"{name} must be a float tensor [states, automaton states, actions], got "
                            f"{value.dtype if isinstance(value, torch.Tensor) else type(value).__name__}"
                            + (f" of shape {tuple(value.shape)}" if isinstance(value, torch.Tensor) else ""))
    if table.shape[1:] != teacher_table.shape[1:]:
        raise ValueError(f"the student's table {tuple(table.shape)} and the teacher's {tuple(teacher_table.shape)} "
                         "must agree on automaton states and actions")
    if not callable(abstraction):
        raise TypeError(f"abstraction must be a callable position → abstract state, got {type(abstraction).__name__}")
    cells = abstraction(torch.arange(table.shape[0]))
    if cells.dtype != torch.long or cells.shape != (table.shape[0],):
        raise ValueError(f"the abstraction must map the {table.shape[0]} student positions to long indices, got "
                         f"{cells.dtype} {tuple(cells.shape)}")
    if int(cells.min()) < 0 or int(cells.max()) >= teacher_table.shape[0]:
        raise ValueError(f"the abstraction maps positions to [{int(cells.min())}, {int(cells.max())}], outside the "
                         f"teacher's {teacher_table.shape[0]} states")
    with torch.no_grad():
        table.copy_(teacher_table.to(table)[cells])
    return table
