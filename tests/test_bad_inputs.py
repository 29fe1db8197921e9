"""Every bad input a run is given is a clear error before any stage (issue 37): a reused dataset,
DFA or teacher that does not fit the run, a damaged or absurd JSON file. Each error names the
option (or the file) and what differs, and no stage has written anything."""

from __future__ import annotations

import json
import os
import shutil
from pathlib import Path

import pytest
import torch
from train_helpers import run_pipeline

from torchrl_automaton._atomic import MAX_JSON_DEPTH
from torchrl_automaton.automata import DFA, MAX_TRANSITIONS
from torchrl_automaton.data import OfflineDataset, collect_dataset
from torchrl_automaton.envs import make_env
from torchrl_automaton.objectives import AutomatonQ
from torchrl_automaton.pipeline import RunRecord, digest
from torchrl_automaton.trainers import TeacherFile

TRUTH = make_env("dungeon_quest").task_dfa()
# deeper than Python's recursion limit: json.loads itself raised a bare RecursionError
DEEP = "[" * 100_000 + "]" * 100_000


@pytest.fixture(scope="module")
def rpni_run(tmp_path_factory) -> Path:
    """A tiny run up to RPNI: its dataset/, dfa.json, run.json and summary.json."""
    out = tmp_path_factory.mktemp("rpni") / "run"
    run_pipeline(out, "stop_after=rpni")
    return out


@pytest.fixture(scope="module")
def small_dataset(tmp_path_factory) -> Path:
    path = tmp_path_factory.mktemp("small") / "dataset"
    collect_dataset("dungeon_quest", "student", num_episodes=8, batch_size=8, seed=0).save(path)
    return path


def nothing_ran(out: Path) -> bool:
    return not any((out / name).exists() for name in ("dataset", "dfa.json", "surrogate_model.pt", "teacher.pt"))


def write_dfa(path: Path, edit) -> Path:
    data = TRUTH.to_dict()
    edit(data)
    path.write_text(json.dumps(data))
    return path


def write_teacher(path: Path, dfa: DFA, states: int, actions: int = 4) -> Path:
    TeacherFile(table=torch.zeros(states, dfa.num_states, actions), dfa=dfa,
                automaton_q=AutomatonQ.zeros(dfa.num_states, dfa.alphabet_size, alphabet=dfa.alphabet),
                metrics=[{"frames": 0.0, "success_rate": 0.0}]).save(path)
    return path


def with_transition(dfa: DFA, state: int, symbol: int, target: int) -> DFA:
    delta = dfa.delta.clone()
    delta[state, symbol] = target
    return DFA(delta, dfa.accepting, dfa.dead, dfa.alphabet)


# -- dataset_path --------------------------------------------------------------------------------

def test_a_dataset_of_another_time_limit_is_refused_naming_both(tmp_path):
    path = tmp_path / "d30"
    collect_dataset("dungeon_quest", "student", num_episodes=8, batch_size=8, seed=0, time_limit=30).save(path)
    with pytest.raises(ValueError, match=rf"dataset_path='{path}': it was collected with time_limit=30, but this "
                                         r"run's time_limit is 150"):
        run_pipeline(tmp_path / "run", f"dataset_path={path}")
    assert nothing_ran(tmp_path / "run")
    run_pipeline(tmp_path / "ok", f"dataset_path={path}", "env.time_limit=30", "stop_after=collect")  # its own


def test_a_dataset_of_another_env_is_refused_naming_dataset_path(tmp_path):
    path = tmp_path / "office"
    collect_dataset("officeworld", "student", num_episodes=8, batch_size=8, seed=0).save(path)
    with pytest.raises(ValueError, match=rf"dataset_path='{path}': it was collected with env='officeworld', but "
                                         r"this run's env is 'dungeon_quest'"):
        run_pipeline(tmp_path / "run", f"dataset_path={path}")
    assert nothing_ran(tmp_path / "run")


# -- dataset meta.json ---------------------------------------------------------------------------

def damaged_meta(src: Path, dst: Path, edit) -> Path:
    shutil.copytree(src, dst)
    meta = json.loads((dst / "meta.json").read_text())
    edit(meta)
    (dst / "meta.json").write_text(json.dumps(meta))
    return dst


def test_a_file_entry_that_is_not_an_object_is_refused_naming_meta_json(small_dataset, tmp_path):
    name = sorted(json.loads((small_dataset / "meta.json").read_text())["files"])[0]
    bad = damaged_meta(small_dataset, tmp_path / "d", lambda meta: meta["files"].__setitem__(name, "big"))
    with pytest.raises(ValueError, match=rf"{bad / 'meta.json'}: file entry '{name}' must be an object"):
        OfflineDataset.load(bad)


@pytest.mark.parametrize("entry", ["../../../../outside", "/etc/hostname", "steps/../../meta.json"])
def test_a_file_entry_outside_the_data_folder_is_refused_before_any_stat(small_dataset, tmp_path, monkeypatch,
                                                                         entry):
    outside = tmp_path / "outside"
    outside.write_bytes(b"x" * 10)  # what ../../../../outside reaches from d/data/a/b
    bad = damaged_meta(small_dataset, tmp_path / "a" / "b" / "d",
                       lambda meta: meta["files"].__setitem__(entry, {"bytes": 10, "sha256": digest(outside)}))
    looked_at = []
    stat = Path.stat
    monkeypatch.setattr(Path, "stat", lambda self, **kw: looked_at.append(os.path.normpath(self)) or stat(self, **kw))
    with pytest.raises(ValueError, match=rf"file entry '{entry}' is not a relative path inside the dataset's data/"):
        OfflineDataset.load(bad)
    assert all(p.startswith(str(bad)) for p in looked_at), looked_at


# -- dfa_path ------------------------------------------------------------------------------------

@pytest.mark.parametrize("edit, message", [
    (lambda d: d.update(accepting=[0, 7]), "the start state 0 is accepting"),
    (lambda d: d.update(accepting=[]), "no accepting state is reachable from the start state 0"),
    (lambda d: d["delta"][6].__setitem__(4, 6), r"no accepting state is reachable .*\(accepting: \[7\]\)"),
])
def test_a_dfa_file_whose_task_is_done_at_once_or_never_is_refused(tmp_path, edit, message):
    path = write_dfa(tmp_path / "dfa.json", edit)
    with pytest.raises(ValueError, match=message):
        DFA.load(path).check_task()
    with pytest.raises(ValueError, match=rf"dfa_path='{path}': .*{message}"):
        run_pipeline(tmp_path / "run", f"dfa_path={path}")
    assert nothing_ran(tmp_path / "run")


def test_a_dfa_file_of_a_million_states_is_refused_by_its_size_before_it_is_read(tmp_path):
    path = tmp_path / "huge.json"
    rows = ",".join(["[0,0,0,0,0]"] * 1_000_000)
    path.write_text(f'{{"format": "torchrl_automaton.dfa", "version": 1, "alphabet": {json.dumps(TRUTH.alphabet)}, '
                    f'"delta": [{rows}], "accepting": [], "dead": []}}')
    with pytest.raises(ValueError, match=r"dfa_path=.*DFA file .* has 1[0-9,]+ bytes, more than the"):
        run_pipeline(tmp_path / "run", f"dfa_path={path}")
    assert nothing_ran(tmp_path / "run")


def test_a_dfa_file_of_more_transitions_than_the_cap_is_refused_by_its_shape(tmp_path):
    states = MAX_TRANSITIONS // 5 + 1
    path = tmp_path / "big.json"
    path.write_text(json.dumps({**TRUTH.to_dict(), "delta": [[0] * 5] * states}, separators=(",", ":")))
    with pytest.raises(ValueError, match=rf"{states:,} states × 5 symbols = {states * 5:,} transitions, more than "
                                         "MAX_TRANSITIONS"):
        DFA.load(path)
    DFA.from_dict({**TRUTH.to_dict(), "delta": [[0] * 5] * (states - 1)})  # at the cap: read


# -- deeply nested JSON: every JSON file the pipeline reads ---------------------------------------

def test_deeply_nested_json_is_a_value_error_naming_the_file(tmp_path, small_dataset):
    deep = tmp_path / "deep.json"
    deep.write_text(DEEP)
    nested = tmp_path / "nested.json"
    nested.write_text("[" * (MAX_JSON_DEPTH + 1) + "]" * (MAX_JSON_DEPTH + 1))  # parses, but too deep to be ours
    for load, what in ((DFA.load, "DFA file"), (RunRecord.load, "run record")):
        with pytest.raises(ValueError, match=rf"{what} '{deep}' is not valid JSON: it nests too deeply"):
            load(deep)
        with pytest.raises(ValueError, match=rf"{what} '{nested}' nests objects and arrays deeper than "
                                             rf"{MAX_JSON_DEPTH} levels"):
            load(nested)
    with pytest.raises(ValueError, match=rf"dfa_path='{deep}': DFA file '{deep}' is not valid JSON: it nests"):
        run_pipeline(tmp_path / "run", f"dfa_path={deep}")
    bad = tmp_path / "d"
    shutil.copytree(small_dataset, bad)
    (bad / "meta.json").write_text(DEEP)
    with pytest.raises(ValueError, match=rf"corrupt dataset metadata {bad / 'meta.json'}: .* nests too deeply"):
        OfflineDataset.load(bad)
    with pytest.raises(ValueError, match=rf"dataset_path='{bad}': corrupt dataset metadata"):
        run_pipeline(tmp_path / "run", f"dataset_path={bad}")


def test_a_deep_dfa_json_or_run_json_in_a_resumed_run_is_refused_naming_it(rpni_run, tmp_path):
    out = tmp_path / "run"
    shutil.copytree(rpni_run, out)
    (out / "dfa.json").write_text(DEEP)
    record = RunRecord.load(out / "run.json")
    record.artifacts["dfa.json"] = digest(out / "dfa.json")  # its digest recorded: only the reader can refuse it
    record.save(out / "run.json")
    with pytest.raises(ValueError, match=rf"DFA file '{out / 'dfa.json'}' is not valid JSON: it nests too deeply"):
        run_pipeline(out, "stop_after=rpni", "resume=true")
    (out / "run.json").write_text(DEEP)
    with pytest.raises(ValueError, match=rf"run record '{out / 'run.json'}' is not valid JSON: it nests too deeply"):
        run_pipeline(out, "stop_after=rpni", "resume=true")


def test_a_damaged_summary_under_skip_done_is_an_error_naming_it(rpni_run, tmp_path):
    out = tmp_path / "run"
    shutil.copytree(rpni_run, out)
    (out / "summary.json").write_text('{"config": ')
    with pytest.raises(ValueError, match=rf"skip_done=true cannot tell whether {out} holds this run: run summary "
                                         rf"'{out / 'summary.json'}' is not valid JSON"):
        run_pipeline(out, "stop_after=rpni", "skip_done=true")
    assert (out / "summary.json").read_text() == '{"config": '  # left for the user to look at


# -- teacher_path --------------------------------------------------------------------------------

def test_a_teacher_of_another_factor_is_refused_before_collect(tmp_path):
    # the default transfer (lifted) reads φ_s at env.factor=1: 100 cells; this teacher's has 25 (factor 2)
    path = write_teacher(tmp_path / "teacher.pt", TRUTH, states=25)
    with pytest.raises(ValueError, match=rf"teacher_path='{path}' holds a table over 25 abstract states × 4 actions, "
                                         r"but this run's surrogate has 100 × 4 .*env.factor=1"):
        run_pipeline(tmp_path / "run", f"teacher_path={path}")
    assert nothing_ran(tmp_path / "run")


def test_a_teacher_of_another_dfa_is_refused_before_any_stage_when_the_dfa_is_known(tmp_path):
    other = with_transition(TRUTH, 0, 0, 1)  # the same repr: only a transition differs
    assert repr(other) == repr(TRUTH)
    path = write_teacher(tmp_path / "teacher.pt", other, states=100)
    for given in (("dfa_source=ground_truth",), (f"dfa_path={write_dfa(tmp_path / 'dfa.json', lambda d: None)}",)):
        with pytest.raises(ValueError, match=rf"teacher_path='{path}' was trained with another automaton than this "
                                             r"run's \(the teacher's vs this run's: δ\(0, none\) = 1 vs 0; they differ "
                                             r"on \['none', 'chest', 'shield', 'dragon'\]\)"):
            run_pipeline(tmp_path / "run", f"teacher_path={path}", *given)
        assert nothing_ran(tmp_path / "run")


def test_a_teacher_of_another_learned_dfa_is_refused_after_rpni_saying_what_differs(rpni_run, tmp_path):
    learned = DFA.load(rpni_run / "dfa.json")
    other = with_transition(learned, 0, 0, 1)
    path = write_teacher(tmp_path / "teacher.pt", other, states=100)
    with pytest.raises(ValueError, match=r"was trained with another automaton .*δ\(0, none\) = 1 vs 0") as info:
        run_pipeline(tmp_path / "run", f"dataset_path={rpni_run / 'dataset'}", f"teacher_path={path}")
    assert "DFA(states=" not in str(info.value)
    assert not (tmp_path / "run" / "surrogate_model.pt").exists()
