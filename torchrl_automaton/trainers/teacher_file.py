"""The teacher as a file: what a later run needs to distil from it without retraining it.

``teacher.pt`` holds plain tensors, numbers, strings, lists and dicts only, so
:meth:`TeacherFile.load` reads it with ``torch.load(weights_only=True)``: a file that holds any
other pickled object is refused before it is built, and loading runs no code. The teacher's DFA
is stored beside its tables (as :meth:`DFA.to_dict`), so a run that reuses the teacher can check
that both use the same automaton over the same symbol names.
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from typing import Any

import torch

from torchrl_automaton._atomic import torch_load_safe, torch_save_atomic
from torchrl_automaton.automata import DFA
from torchrl_automaton.objectives import AutomatonQ

__all__ = ["TeacherFile"]

_FORMAT = "torchrl_automaton.teacher"
_VERSION = 1


@dataclass
class TeacherFile:
    """A trained tabular teacher: its Q table, its automaton-level ``AutomatonQ`` and its record.

    Attributes:
        table: float ``[S, Q, A]``, the teacher's ``Q(ŝ, ω, a)`` over the surrogate's states.
        automaton_q: ``Q_avg[ω, σ]`` and counts of the teacher's experience.
        dfa: the automaton the teacher was trained with (ω indexes its states).
        metrics: the teacher's evaluation rows (``frames``, ``success_rate``, ...).
        success: ``{"exact": p, "optimal": p*}``, the greedy table's exact success probability
            in the surrogate and the surrogate's optimum, or ``None``.
        loss: the teacher's loss ``state_dict``.
        config: the teacher's training configuration as a plain dict.
        sources: the SHA-256 of the data the teacher was trained from (``{"dataset": sha}``, as
            :func:`~torchrl_automaton.pipeline.digest` computes it), so that a run that reuses
            the teacher can check it is its data; ``{}`` where unknown (a teacher with no
            dataset, or one saved before teachers recorded it).

    Example:
        >>> import tempfile, torch
        >>> from torchrl_automaton.automata import DFA
        >>> from torchrl_automaton.objectives import AutomatonQ
        >>> from torchrl_automaton.trainers import TeacherFile
        >>> dfa = DFA.from_transitions(2, ("none", "goal"), {(0, 1): 1}, accepting=[1])
        >>> teacher = TeacherFile(table=torch.zeros(4, 2, 3), dfa=dfa,
        ...                       automaton_q=AutomatonQ.zeros(2, 2, alphabet=dfa.alphabet),
        ...                       metrics=[{"frames": 0.0, "success_rate": 0.0}])
        >>> with tempfile.TemporaryDirectory() as tmp:
        ...     teacher.save(f"{tmp}/teacher.pt")
        ...     again = TeacherFile.load(f"{tmp}/teacher.pt")
        >>> again.table.shape, again.dfa == dfa
        (torch.Size([4, 2, 3]), True)
    """

    table: torch.Tensor
    automaton_q: AutomatonQ
    dfa: DFA
    metrics: list[dict[str, float]]
    success: dict[str, float] | None = None
    loss: dict[str, torch.Tensor] = field(default_factory=dict)
    config: dict[str, Any] = field(default_factory=dict)
    sources: dict[str, str] = field(default_factory=dict)

    def __post_init__(self) -> None:
        if not isinstance(self.table, torch.Tensor) or not self.table.is_floating_point() or self.table.ndim != 3:
            raise ValueError(f"table must be a float tensor [states, automaton states, actions], got "
                             f"{getattr(self.table, 'dtype', type(self.table).__name__)} "
                             f"{tuple(getattr(self.table, 'shape', ()))}")
        if not isinstance(self.dfa, DFA):
            raise TypeError(f"dfa must be a DFA, got {type(self.dfa).__name__}")
        if not isinstance(self.automaton_q, AutomatonQ):
            raise TypeError(f"automaton_q must be an AutomatonQ, got {type(self.automaton_q).__name__}")
        q = self.dfa.num_states
        if self.table.shape[1] != q or self.automaton_q.num_states != q:
            raise ValueError(f"the table has {self.table.shape[1]} and automaton_q {self.automaton_q.num_states} "
                             f"automaton states, but the DFA has {q}")
        if self.automaton_q.alphabet is not None and self.automaton_q.alphabet != self.dfa.alphabet:
            raise ValueError(f"automaton_q's alphabet {self.automaton_q.alphabet} is not the DFA's {self.dfa.alphabet}")
        if self.automaton_q.alphabet_size != self.dfa.alphabet_size:
            raise ValueError(f"automaton_q has {self.automaton_q.alphabet_size} symbols, the DFA "
                             f"{self.dfa.alphabet_size}")
        if (not isinstance(self.metrics, list) or not self.metrics
                or not all(isinstance(row, dict) and all(isinstance(k, str) and _is_real(v) for k, v in row.items())
                           for row in self.metrics)):
            raise ValueError("metrics must be a non-empty list of {name: number} rows")
        if self.success is not None and (not isinstance(self.success, dict) or set(self.success) != {"exact", "optimal"}
                                         or not all(_is_real(v) and 0.0 <= v <= 1.0
                                                    for v in self.success.values())):
            raise ValueError(f"success must be None or {{'exact': p, 'optimal': p}} with p in [0, 1], "
                             f"got {self.success!r}")
        if not isinstance(self.loss, dict) or not all(isinstance(v, torch.Tensor) for v in self.loss.values()):
            raise ValueError("loss must be a state dict of tensors")
        if not isinstance(self.config, dict):
            raise ValueError(f"config must be a dict, got {type(self.config).__name__}")
        if not isinstance(self.sources, dict) or not all(isinstance(k, str) and isinstance(v, str)
                                                         for k, v in self.sources.items()):
            raise ValueError(f"sources must be a dict of SHA-256 strings, got {self.sources!r}")

    def save(self, path: str | os.PathLike) -> None:
        """Write ``teacher.pt`` atomically (plain tensors and containers only)."""
        torch_save_atomic({"format": _FORMAT, "version": _VERSION, "table": self.table,
                           "automaton_q": self.automaton_q.state_dict(), "dfa": self.dfa.to_dict(),
                           "metrics": self.metrics, "success": self.success, "loss": dict(self.loss),
                           "config": self.config, "sources": self.sources}, path, "the teacher")

    @classmethod
    def load(cls, path: str | os.PathLike) -> TeacherFile:
        """Read a file written by :meth:`save`; anything else raises ``ValueError`` naming ``path``
        and what is wrong (and no code in the file runs)."""
        source = os.fspath(path)
        data = torch_load_safe(path, "teacher file")
        if not isinstance(data, dict) or data.get("format") != _FORMAT:
            raise ValueError(f"{source!r} is not a teacher file (format {_FORMAT!r} expected; a teacher.pt "
                             "written before that format existed must be retrained)")
        if data.get("version") != _VERSION:
            raise ValueError(f"teacher file {source!r} has version {data.get('version')!r}; this library reads "
                             f"version {_VERSION}")
        missing = sorted({"table", "automaton_q", "dfa", "metrics", "success", "loss", "config"} - set(data))
        if missing:
            raise ValueError(f"teacher file {source!r} lacks {missing}")
        try:
            return cls(table=data["table"], automaton_q=AutomatonQ.from_state_dict(data["automaton_q"], source=source),
                       dfa=DFA.from_dict(data["dfa"]), metrics=data["metrics"], success=data["success"],
                       loss=data["loss"], config=data["config"],
                       sources=data.get("sources", {}))  # absent in a teacher.pt saved before it was recorded
        except (TypeError, ValueError) as err:
            raise ValueError(f"corrupt teacher file {source!r}: {err}") from err


def _is_real(value: Any) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool)
