"""Which stages a method needs, and which artifacts a run reads instead of making them.

Example:
    >>> from types import SimpleNamespace as NS
    >>> cfg = NS(stop_after=None, baseline="automaton", dfa_source="learned", distill=False,
    ...          env=NS(surrogate_source="teacher_env"), dataset_path=None, dfa_path=None, teacher_path="t.pt")
    >>> plan(cfg).stages  # no teacher without distillation
    ('collect', 'rpni', 'student')
    >>> cfg.distill = True
    >>> p = plan(cfg)
    >>> p.stages, p.reused
    (('collect', 'rpni', 'surrogate', 'teacher', 'student'), {'teacher.pt': PosixPath('t.pt')})
"""

from __future__ import annotations

from collections.abc import Collection
from dataclasses import dataclass, field
from pathlib import Path

from torchrl_automaton.pipeline.surrogate_data import source_role

__all__ = ["ARTIFACTS", "MADE_BY", "STAGES", "Plan", "method_stages", "plan"]

STAGES = ("collect", "rpni", "surrogate", "teacher", "student")
#: each reusable artifact and the config key that names a given one
ARTIFACTS = {"dataset": "dataset_path", "dfa.json": "dfa_path", "teacher.pt": "teacher_path"}
#: the stage that makes (or, given, reads) each reusable artifact
MADE_BY = {"dataset": "collect", "dfa.json": "rpni", "teacher.pt": "teacher"}


@dataclass(frozen=True)
class Plan:
    """``stages``: the stages to run, in order. ``reused``: artifact name → the file it is read
    from instead of being made (a path the config gives, or this run directory's own on resume)."""

    stages: tuple[str, ...]
    reused: dict[str, Path] = field(default_factory=dict)


def plan(cfg, out: Path | None = None, resumable: Collection[str] = ()) -> Plan:
    """The stages ``cfg``'s method needs (all up to ``stop_after`` if set): no surrogate or teacher
    without distillation, no data or DFA for ``no_automaton``/``qas`` or with
    ``dfa_source=ground_truth`` and no distillation. ``resumable``: the artifacts of ``out`` that
    resume verified as this run's own; a path the config gives wins over them."""
    stages = STAGES[:STAGES.index(cfg.stop_after) + 1] if cfg.stop_after is not None else method_stages(cfg)
    reused = {}
    for name, key in ARTIFACTS.items():
        given = getattr(cfg, key)
        if given is not None:
            reused[name] = Path(given)
        elif name in resumable and out is not None:
            reused[name] = out / name
    return Plan(tuple(stages), reused)


def method_stages(cfg) -> tuple[str, ...]:
    """The stages ``cfg``'s method needs to train its student, whatever ``stop_after`` says: a
    given artifact whose stage is not among them would be ignored."""
    learned = cfg.baseline in ("automaton", "crm") and cfg.dfa_source == "learned"
    abstracted = source_role(cfg.env.surrogate_source) == "student"
    needed = {"collect": learned or (cfg.distill and abstracted), "rpni": learned, "surrogate": cfg.distill,
              "teacher": cfg.distill, "student": True}
    return tuple(stage for stage in STAGES if needed[stage])
