"""What the pipeline's stages hand each other, each with ``save``/``load`` in a safe format.

| stage | artifact | file(s) in the run directory |
|---|---|---|
| collect | :class:`~torchrl_automaton.data.OfflineDataset` | ``dataset/`` |
| rpni | :class:`~torchrl_automaton.automata.DFA` | ``dfa.json`` (+ ``dfa.dot``, ``dfa.png``) |
| surrogate | :class:`Surrogate` | ``surrogate_model.pt`` |
| teacher | :class:`~torchrl_automaton.trainers.TeacherFile` (its table and ``AutomatonQ``) | ``teacher.pt`` |
| student | :class:`Student` | ``student.pt``, ``student_metrics.csv`` |
| the run | :class:`Summary` | ``summary.json`` |

Tensor files hold plain tensors and containers only and are read with
``torch.load(weights_only=True)``; the rest is JSON or CSV. Every file is written atomically.
"""

from __future__ import annotations

import csv
import io
import json
import os
from dataclasses import dataclass, field
from typing import Any

import torch

from torchrl_automaton._atomic import json_load_safe, torch_load_safe, torch_save_atomic, write_atomic
from torchrl_automaton.surrogate import SurrogateEnv, TransitionModel

__all__ = ["Student", "Summary", "Surrogate", "curve_figures", "read_csv", "write_csv", "write_json"]


def write_json(path: str | os.PathLike, data: dict) -> None:
    """``data`` as indented, key-sorted JSON (the same data ⇒ the same bytes), atomically."""
    write_atomic(path, (json.dumps(data, indent=1, sort_keys=True) + "\n").encode())


def write_csv(path: str | os.PathLike, rows: list[dict[str, float]]) -> None:
    """Rows of one set of columns (the first row's) as CSV, atomically."""
    stream = io.StringIO()
    writer = csv.DictWriter(stream, fieldnames=list(rows[0]))
    writer.writeheader()
    writer.writerows(rows)
    write_atomic(path, stream.getvalue().encode())


def read_csv(path: str | os.PathLike) -> list[dict[str, float]]:
    """The rows :func:`write_csv` wrote, every value a float."""
    with open(path, newline="") as f:
        return [{k: float(v) for k, v in row.items()} for row in csv.DictReader(f)]


def curve_figures(metrics: list[dict[str, float]], threshold: float = 0.9) -> dict[str, float | None]:
    """Frames to the first evaluation at ``threshold`` success, final figures, the normalised
    area under the success curve (trapezoids over frames) and how well the student held:
    ``share_at_90_after_first`` (the share of the evaluations after the first at ≥ ``threshold``)
    and ``min_success_after_first`` (their lowest success), ``None`` with a single evaluation.
    A student that starts from a teacher is judged from its start on: one evaluation at 0%
    after it is a start lost.

    Example:
        >>> rows = [{"frames": 0, "success_rate": 0.0}, {"frames": 10, "success_rate": 1.0},
        ...         {"frames": 20, "success_rate": 0.5}]
        >>> curve_figures(rows)  # doctest: +NORMALIZE_WHITESPACE
        {'frames_to_90': 10, 'success_auc': 0.625, 'share_at_90_after_first': 0.5,
         'min_success_after_first': 0.5, 'frames': 20, 'success_rate': 0.5}
    """
    frames = [m["frames"] for m in metrics]
    success = [m["success_rate"] for m in metrics]
    area = sum((f1 - f0) * (s0 + s1) / 2 for f0, f1, s0, s1 in zip(frames, frames[1:], success, success[1:]))
    first = next((f for f, s in zip(frames, success) if s >= threshold), None)
    later = success[1:]
    return {"frames_to_90": first, "success_auc": area / frames[-1] if frames[-1] else 0.0,
            "share_at_90_after_first": sum(s >= threshold for s in later) / len(later) if later else None,
            "min_success_after_first": min(later) if later else None, **metrics[-1]}


@dataclass
class Surrogate:
    """The learned teacher MDP: its :class:`TransitionModel` (counts under φ_s, φ_a), its
    episode length and where its data came from (``source``).

    Example:
        >>> import tempfile
        >>> from torchrl_automaton.pipeline import build_surrogate
        >>> env = build_surrogate("dungeon_quest", "teacher_env", num_episodes=20)
        >>> surrogate = Surrogate(env.model, env.time_limit, "teacher_env")
        >>> with tempfile.TemporaryDirectory() as tmp:
        ...     surrogate.save(f"{tmp}/surrogate_model.pt")
        ...     again = Surrogate.load(f"{tmp}/surrogate_model.pt")
        >>> again.time_limit == surrogate.time_limit, again.env(batch_size=4, seed=0).batch_size
        (True, torch.Size([4]))
    """

    model: TransitionModel
    time_limit: int
    source: str

    def __post_init__(self) -> None:
        if not isinstance(self.model, TransitionModel):
            raise TypeError(f"model must be a TransitionModel, got {type(self.model).__name__}")
        if isinstance(self.time_limit, bool) or not isinstance(self.time_limit, int) or self.time_limit < 1:
            raise ValueError(f"time_limit must be an int >= 1, got {self.time_limit!r}")

    def env(self, batch_size: int, seed: int) -> SurrogateEnv:
        """A batched :class:`SurrogateEnv` sampling this model."""
        return SurrogateEnv(self.model, time_limit=self.time_limit, batch_size=[batch_size], seed=seed)

    def summary(self) -> dict[str, Any]:
        return {"source": self.source, "states": self.model.num_states, "actions": self.model.num_actions,
                "transitions": int(self.model.counts.sum()), "time_limit": self.time_limit}

    def save(self, path: str | os.PathLike) -> None:
        """The model's file, its ``info`` recording the time limit and source (on a copy: the
        caller's model is left as it is)."""
        model = self.model.with_smoothing()
        model.info = {**model.info, "time_limit": self.time_limit, "source": self.source}
        model.save(path)

    @classmethod
    def load(cls, path: str | os.PathLike) -> Surrogate:
        model = TransitionModel.load(path)
        if "time_limit" not in model.info or "source" not in model.info:
            raise ValueError(f"{os.fspath(path)!r} is a transition model without a surrogate's time_limit and source")
        return cls(model, model.info["time_limit"], model.info["source"])


@dataclass
class Student:
    """The trained student: its loss ``state_dict`` (the tabular student's table, or the
    networks), its training config, its evaluation rows and what its start from the teacher
    measured (``figures``: a fitted prior's MSE, the advice potential's range).

    Example:
        >>> import tempfile, torch
        >>> student = Student(loss={"table": torch.zeros(3, 2, 4)}, config={"algo": "qlearning"},
        ...                   metrics=[{"frames": 0.0, "success_rate": 0.0}])
        >>> with tempfile.TemporaryDirectory() as tmp:
        ...     student.save(tmp)
        ...     Student.load(tmp).loss["table"].shape
        torch.Size([3, 2, 4])
    """

    loss: dict[str, torch.Tensor]
    config: dict[str, Any]
    metrics: list[dict[str, float]]
    figures: dict[str, dict[str, float]] = field(default_factory=dict)

    def save(self, directory: str | os.PathLike) -> None:
        """``student.pt`` (tensors and plain containers) and ``student_metrics.csv``."""
        torch_save_atomic({"loss": self.loss, "config": self.config}, os.path.join(directory, "student.pt"))
        write_csv(os.path.join(directory, "student_metrics.csv"), self.metrics)

    @classmethod
    def load(cls, directory: str | os.PathLike) -> Student:
        data = torch_load_safe(os.path.join(directory, "student.pt"), "student file")
        if not isinstance(data, dict) or not isinstance(data.get("loss"), dict):
            raise ValueError(f"{os.path.join(directory, 'student.pt')!r}: expected a dict with a 'loss' state dict")
        return cls(loss=data["loss"], config=data.get("config", {}),
                   metrics=read_csv(os.path.join(directory, "student_metrics.csv")))


class Summary(dict):
    """A run's ``summary.json``: its config (less where artifacts come from), every stage's
    figures and the code's git commit. The same code, config and seed give the same file."""

    def save(self, path: str | os.PathLike) -> None:
        write_json(path, self)

    @classmethod
    def load(cls, path: str | os.PathLike) -> Summary:
        """Read ``summary.json``; a missing, damaged or foreign file raises ``ValueError`` naming it."""
        data = json_load_safe(path, "run summary")
        if not isinstance(data, dict):
            raise ValueError(f"{os.fspath(path)!r} is not a run summary (a JSON object expected)")
        return cls(data)
