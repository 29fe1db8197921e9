"""The pipeline as library calls: the layering DESIGN.md fixes, the planner, the stage
artifacts' files, and a stage run alone giving what ``run`` gives."""

from __future__ import annotations

import ast
from pathlib import Path
from types import SimpleNamespace as NS

import pytest
import torch
from train_helpers import TINY, compose

import torchrl_automaton
from torchrl_automaton.automata import edsm, rpni, sat_dfa
from torchrl_automaton.pipeline import Student, Summary, Surrogate, plan, run, stages
from torchrl_automaton.surrogate import TransitionModel
from torchrl_automaton.trainers import TeacherFile

PACKAGE = Path(torchrl_automaton.__file__).parent


def imported_modules(path: Path) -> set[str]:
    """The modules a file imports, at any depth of its code (docstring examples are not code)."""
    names = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            names |= {alias.name for alias in node.names}
        elif isinstance(node, ast.ImportFrom) and node.module:
            names.add(node.module)
    return names


@pytest.mark.parametrize("layer, forbidden", [
    ("surrogate", ("torchrl_automaton.envs", "torchrl_automaton.data", "torchrl_automaton.trainers",
                   "torchrl_automaton.pipeline")),
    ("automata", ("torchrl", "torchrl_automaton.envs", "torchrl_automaton.surrogate")),
    ("objectives", ("torchrl_automaton.trainers", "torchrl_automaton.pipeline")),
    ("trainers", ("torchrl_automaton.pipeline",)),
])
def test_a_layer_imports_nothing_above_it(layer, forbidden):
    offending = {f"{path.name}: {name}" for path in (PACKAGE / layer).rglob("*.py")
                 for name in imported_modules(path)
                 if any(name == f or name.startswith(f + ".") for f in forbidden)}
    assert not offending


def test_the_layering_check_sees_a_lazy_import(tmp_path):
    module = tmp_path / "m.py"
    module.write_text('"""\n>>> from torchrl_automaton.envs import make_env\n"""\n'
                      "def f():\n    from torchrl_automaton.data import collect\n")
    assert imported_modules(module) == {"torchrl_automaton.data"}  # the docstring's is not code


def _cfg(**overrides):
    base = dict(stop_after=None, baseline="automaton", dfa_source="learned", distill=True,
                env=NS(surrogate_source="teacher_env"), dataset_path=None, dfa_path=None, teacher_path=None)
    return NS(**{**base, **overrides})


@pytest.mark.parametrize("overrides, expected", [
    ({}, ("collect", "rpni", "surrogate", "teacher", "student")),
    ({"distill": False}, ("collect", "rpni", "student")),
    ({"baseline": "crm"}, ("collect", "rpni", "surrogate", "teacher", "student")),
    ({"baseline": "qas", "distill": False}, ("student",)),
    ({"baseline": "no_automaton", "distill": False}, ("student",)),
    ({"dfa_source": "ground_truth"}, ("surrogate", "teacher", "student")),  # teacher-map data: no student data
    ({"dfa_source": "ground_truth", "env": NS(surrogate_source="student_abstracted")},
     ("collect", "surrogate", "teacher", "student")),
    ({"dfa_source": "ground_truth", "distill": False}, ("student",)),
    ({"stop_after": "surrogate", "distill": False}, ("collect", "rpni", "surrogate")),
])
def test_the_planner_runs_what_a_method_needs(overrides, expected):
    assert plan(_cfg(**overrides)).stages == expected


def test_the_planner_reads_given_artifacts_before_the_run_directorys(tmp_path):
    cfg = _cfg(dfa_path="given/dfa.json")
    reused = plan(cfg, tmp_path, resumable={"dataset", "dfa.json"}).reused
    assert reused == {"dataset": tmp_path / "dataset", "dfa.json": Path("given/dfa.json")}
    assert plan(cfg).reused == {"dfa.json": Path("given/dfa.json")}  # no run directory: nothing resumed


def test_stages_alone_give_what_run_gives(tmp_path):
    cfg = compose(*TINY, "logger=none")
    summary = run(cfg, tmp_path / "run")
    dataset = stages.collect(cfg)
    dfa = stages.learn_automaton(cfg, dataset)
    surrogate = stages.surrogate(cfg, dataset)
    teacher = stages.teacher(cfg, surrogate, dfa)
    student = stages.student(cfg, dfa, teacher=teacher, surrogate=surrogate, dataset=dataset)
    saved = TeacherFile.load(tmp_path / "run" / "teacher.pt")
    assert dfa == saved.dfa and torch.equal(teacher.table, saved.table)
    assert Surrogate.load(tmp_path / "run" / "surrogate_model.pt").summary() == surrogate.summary()
    again = Student.load(tmp_path / "run")
    assert student.metrics == again.metrics
    assert all(torch.equal(student.loss[k], again.loss[k]) for k in again.loss)
    assert Summary.load(tmp_path / "run" / "summary.json") == summary
    with pytest.raises(ValueError, match="needs the teacher"):
        stages.student(cfg, dfa, dataset=dataset)


def test_the_automaton_is_learned_by_the_configured_learner():
    dataset = stages.collect(compose(*TINY, "dataset.episodes=250"))  # where the two learners disagree
    by = {name: function(dataset.traces(), alphabet_size=len(dataset.alphabet), alphabet=dataset.alphabet)
          for name, function in (("rpni", rpni), ("edsm", edsm), ("sat", sat_dfa))}
    assert len({dfa.to_json() for dfa in by.values()}) == 3
    for name, dfa in by.items():
        assert stages.learn_automaton(compose(*TINY, "dataset.episodes=250", f"automaton.learner={name}"),
                                      dataset) == dfa
    assert stages.learn_automaton(compose(*TINY, "dataset.episodes=250"), dataset) == by["sat"]  # the default


def test_a_transition_model_without_a_surrogates_record_is_refused(tmp_path):
    model = TransitionModel.from_transitions(*(torch.zeros(1, dtype=torch.long),) * 5, 2, 1, ("none",))
    model.save(tmp_path / "m.pt")
    with pytest.raises(ValueError, match="without a surrogate's time_limit"):
        Surrogate.load(tmp_path / "m.pt")
    with pytest.raises(ValueError, match="time_limit must be an int"):
        Surrogate(model, 0, "teacher_env")
