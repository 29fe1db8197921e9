"""The artifacts a run is given instead of making them (``dataset_path=``, ``dfa_path=``,
``teacher_path=``, or the run directory's own on resume), read and checked against the run
before its first stage: each error names the option (or the run directory's file) and what
differs.

A teacher's table is indexed by the surrogate's abstract states and actions, so its shape is
checked against φ_s and φ_a of this run's config, which are known before any data exists; its
DFA is checked as soon as this run's DFA is known (before any stage with ``dfa_source=
ground_truth`` or a given DFA, right after RPNI otherwise), naming what differs.
"""

from __future__ import annotations

import os
from pathlib import Path

from torchrl_automaton.automata import DFA
from torchrl_automaton.data import OfflineDataset, env_signature
from torchrl_automaton.pipeline.surrogate_data import default_abstractions
from torchrl_automaton.trainers import TeacherFile

__all__ = ["check_teacher_dfa", "load_dataset", "load_dfa", "load_teacher", "source_name"]


def source_name(key: str, given: str | os.PathLike | None, path: Path) -> str:
    """How errors name an artifact: ``key=path`` when the config gives it, else its file."""
    return f"{key}={os.fspath(given)!r}" if given is not None else os.fspath(path)


def load_dataset(path: str | os.PathLike, where: str, cfg, env) -> OfflineDataset:
    """The dataset at ``path`` for this run's student ``env``: collected in the env ``cfg``
    names, its student map, at the env's time limit (the surrogate's episodes take the dataset's),
    and of the env's signature (:meth:`OfflineDataset.check_env`)."""
    try:
        dataset = OfflineDataset.load(path)
        meta, limit = dataset.meta, env_signature(env)["time_limit"]
        for field, theirs, ours in (("env", meta.get("env"), cfg.env.name), ("role", meta.get("role"), "student"),
                                    ("time_limit", meta.get("time_limit"), limit)):
            if theirs is not None and theirs != ours:
                raise ValueError(f"it was collected with {field}={theirs!r}, but this run's {field} is {ours!r}")
        dataset.check_env(env)
    except ValueError as err:
        raise ValueError(f"{where}: {err}") from err
    return dataset


def load_dfa(path: str | os.PathLike, where: str, env) -> DFA:
    """A DFA file for ``env``: its symbols matched to the env's by name, and a task automaton
    (:meth:`DFA.check_task`)."""
    try:
        return DFA.load(path).relabel(env.alphabet).check_task(f"DFA file {os.fspath(path)!r}")
    except ValueError as err:
        raise ValueError(f"{where}: {err}") from err


def load_teacher(path: str | os.PathLike, where: str, cfg, env, dfa: DFA | None) -> TeacherFile:
    """The teacher file at ``path`` for this run: trained over ``env``'s symbols, its table over
    the abstract states and actions of this run's φ_s and φ_a (``env.factor``,
    ``env.grid_shape``, ``env.surrogate_source``) and, when this run's ``dfa`` is already known,
    with that DFA (:func:`check_teacher_dfa`)."""
    teacher = TeacherFile.load(path)
    if teacher.dfa.alphabet != env.alphabet:
        raise ValueError(f"{where} was trained over the symbols {teacher.dfa.alphabet}, but {cfg.env.name!r} labels "
                         f"steps with {env.alphabet}")
    phi_s, phi_a = default_abstractions(cfg.env.name, cfg.env.surrogate_source, factor=cfg.env.factor,
                                        grid_shape=cfg.env.grid_shape)
    states, _, actions = teacher.table.shape
    if (states, actions) != (phi_s.size, phi_a.size):
        raise ValueError(f"{where} holds a table over {states} abstract states × {actions} actions, but this run's "
                         f"surrogate has {phi_s.size} × {phi_a.size} ({phi_s!r} with env.surrogate_source="
                         f"{cfg.env.surrogate_source}, env.factor={cfg.env.factor}, env.grid_shape="
                         f"{list(cfg.env.grid_shape)}): it was trained with another abstraction")
    if dfa is not None:
        check_teacher_dfa(teacher, dfa, where)
    return teacher


def check_teacher_dfa(teacher: TeacherFile, dfa: DFA, where: str) -> None:
    """Refuse a teacher trained with another automaton than this run's ``dfa``, saying what
    differs (its table's ω is that DFA's numbering, so only the same DFA will do)."""
    difference = teacher.dfa.difference(dfa)
    if difference is not None:
        raise ValueError(f"{where} was trained with another automaton than this run's (the teacher's vs this "
                         f"run's: {difference})")
