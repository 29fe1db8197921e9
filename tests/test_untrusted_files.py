"""Nothing loaded from disk runs code: a pickle payload planted in every file the pipeline reads,
through every path-taking option and in a resumed run directory, is refused with a clear error
and never executes. The 'quiet' variants hold the real artifact plus one pickled entry (before,
those ran their payload and let the run finish with exit 0)."""

from __future__ import annotations

import json
import os
import shutil
import sys
from pathlib import Path

import pytest
import torch
from tensordict import NonTensorData, TensorDict
from train_helpers import ROOT, run_pipeline

from torchrl_automaton._atomic import torch_load_safe
from torchrl_automaton.data import OfflineDataset
from torchrl_automaton.pipeline import RunRecord, digest
from torchrl_automaton.trainers import TeacherFile, load_checkpoint


class Payload:
    """Unpickling this runs ``touch marker``."""

    def __init__(self, marker: Path) -> None:
        self.marker = str(marker)

    def __reduce__(self):
        return (os.system, (f"touch {self.marker}",))



@pytest.fixture(scope="module")
def finished(tmp_path_factory) -> Path:
    """A finished tiny run: every artifact the pipeline writes, to copy and tamper with."""
    out = tmp_path_factory.mktemp("finished") / "run"
    run_pipeline(out)
    return out


@pytest.fixture
def marker(tmp_path) -> Path:
    path = tmp_path / "payload_ran"
    yield path
    assert not path.exists(), "the planted payload ran"


def quiet(src: Path, dst: Path, marker: Path) -> Path:
    """The torch file ``src`` as written, plus one pickled entry."""
    data = torch.load(src, weights_only=True)
    data["extra"] = Payload(marker)
    torch.save(data, dst)
    return dst


def loud(dst: Path, marker: Path) -> Path:
    torch.save(Payload(marker), dst)
    return dst


def planted_dataset(src: Path, dst: Path, marker: Path) -> Path:
    """The dataset folder ``src`` with a pickled entry among its tensors, its file table redone
    (``meta.json`` is not protected, so the checksums are no defence)."""
    shutil.copytree(src, dst)
    data = TensorDict.load_memmap(dst / "data", allow_pickle=False).clone()
    shutil.rmtree(dst / "data")
    TensorDict({**data.to_dict(), "extra": NonTensorData(Payload(marker))}, batch_size=[]).memmap(dst / "data")
    meta = json.loads((dst / "meta.json").read_text())
    meta["files"] = {p.relative_to(dst / "data").as_posix(): {"bytes": p.stat().st_size, "sha256": digest(p)}
                     for p in sorted((dst / "data").rglob("*")) if p.is_file()}
    (dst / "meta.json").write_text(json.dumps(meta))
    return dst


@pytest.mark.parametrize("make", [quiet, loud], ids=["quiet", "loud"])
def test_teacher_path_payload_is_refused_before_any_stage(finished, tmp_path, marker, make):
    bad = make(finished / "teacher.pt", tmp_path / "teacher.pt", marker) if make is quiet else make(
        tmp_path / "teacher.pt", marker)
    out = tmp_path / "run"
    with pytest.raises(ValueError, match="not a readable teacher file.*could run code"):
        run_pipeline(out, f"teacher_path={bad}")
    assert not (out / "dataset").exists()  # refused before the first stage


def test_dataset_path_payload_is_refused(finished, tmp_path, marker):
    bad = planted_dataset(finished / "dataset", tmp_path / "dataset", marker)
    with pytest.raises(ValueError, match="corrupt dataset tensors.*pickled"):
        OfflineDataset.load(bad)
    with pytest.raises(ValueError, match="corrupt dataset tensors"):
        run_pipeline(tmp_path / "run", f"dataset_path={bad}")


def test_dfa_path_that_is_a_pickle_is_refused(tmp_path, marker):
    bad = loud(tmp_path / "dfa.json", marker)
    with pytest.raises(ValueError, match="dfa_path=.*not readable JSON text"):
        run_pipeline(tmp_path / "run", f"dfa_path={bad}")


def killed_copy(finished: Path, tmp_path: Path) -> Path:
    """A copy of the finished run as if it had been killed during the student stage."""
    out = tmp_path / "resume"
    shutil.copytree(finished, out)
    (out / "summary.json").unlink()
    return out


def plant_teacher(finished: Path, out: Path, marker: Path) -> None:
    quiet(finished / "teacher.pt", out / "teacher.pt", marker)


def plant_dataset(finished: Path, out: Path, marker: Path) -> None:
    shutil.rmtree(out / "dataset")
    planted_dataset(finished / "dataset", out / "dataset", marker)


@pytest.mark.parametrize("name, plant, refusal", [
    ("teacher.pt", plant_teacher, "not a readable teacher file.*could run code"),
    ("dataset", plant_dataset, "corrupt dataset tensors"),
])
def test_a_planted_artifact_in_a_resumed_run_is_refused_even_with_its_digest_recorded(finished, tmp_path, marker,
                                                                                       name, plant, refusal):
    out = killed_copy(finished, tmp_path)
    plant(finished, out, marker)
    with pytest.raises(ValueError, match=f"{name} changed since this run wrote it"):
        run_pipeline(out, "resume=true")
    # an attacker who also rewrites run.json still cannot run code: the file is read safely
    record = RunRecord.load(out / "run.json")
    record.artifacts[name] = digest(out / name)
    record.save(out / "run.json")
    with pytest.raises(ValueError, match=refusal):
        run_pipeline(out, "resume=true")


def test_planted_student_checkpoint_in_a_resumed_run_is_refused(finished, tmp_path, marker):
    out = killed_copy(finished, tmp_path)
    quiet(finished / "student_checkpoint.pt", out / "student_checkpoint.pt", marker)
    with pytest.raises(ValueError, match="student_checkpoint.pt changed since this run wrote it"):
        run_pipeline(out, "resume=true")
    record = RunRecord.load(out / "run.json")  # also with its digest recorded: read safely, refused
    record.artifacts["student_checkpoint.pt"] = digest(out / "student_checkpoint.pt")
    record.save(out / "run.json")
    with pytest.raises(ValueError, match="not a readable training checkpoint.*could run code"):
        run_pipeline(out, "resume=true")


def test_student_values_refuses_a_planted_student_file(tmp_path, marker):
    import importlib.util

    spec = importlib.util.spec_from_file_location("student_values_script", ROOT / "experiments" / "student_values.py")
    module = sys.modules.setdefault("student_values_script", importlib.util.module_from_spec(spec))
    spec.loader.exec_module(module)
    run = tmp_path / "run"
    run.mkdir()
    torch.save({"loss": {"x.table": torch.zeros(2, 2, 2)}, "config": Payload(marker)}, run / "student.pt")
    with pytest.raises(ValueError, match="not a readable student file"):
        module.load_table(run)


@pytest.mark.parametrize("damage", ["truncated", "random", "other format", "incomplete", "folder", "missing"])
def test_teacher_file_damage_gives_a_value_error_naming_the_file(finished, tmp_path, damage):
    path = tmp_path / "teacher.pt"
    blob = (finished / "teacher.pt").read_bytes()
    if damage == "truncated":
        path.write_bytes(blob[: len(blob) // 2])
    elif damage == "random":
        path.write_bytes(bytes(range(256)) * 8)
    elif damage == "other format":
        torch.save({"loss": {}, "metrics": []}, path)  # a teacher.pt from before the format field
    elif damage == "incomplete":
        data = torch.load(finished / "teacher.pt", weights_only=True)
        del data["dfa"]
        torch.save(data, path)
    elif damage == "folder":
        path.mkdir()
    with pytest.raises(ValueError, match="teacher"):
        TeacherFile.load(path)


def test_teacher_file_round_trip_keeps_every_field(finished):
    teacher = TeacherFile.load(finished / "teacher.pt")
    again_path = finished.parent / "again.pt"
    teacher.save(again_path)
    again = TeacherFile.load(again_path)
    assert torch.equal(again.table, teacher.table) and again.dfa == teacher.dfa
    assert torch.equal(again.automaton_q.q_avg, teacher.automaton_q.q_avg)
    assert (again.metrics, again.success, again.config) == (teacher.metrics, teacher.success, teacher.config)
    assert again.loss.keys() == teacher.loss.keys()


def test_safe_loader_refuses_pickles_and_damaged_checkpoints(finished, tmp_path, marker):
    with pytest.raises(ValueError, match="could run code"):
        torch_load_safe(loud(tmp_path / "x.pt", marker), "thing")
    (tmp_path / "cut.pt").write_bytes((finished / "student_checkpoint.pt").read_bytes()[:1000])
    with pytest.raises(ValueError, match="not a readable training checkpoint"):
        load_checkpoint(tmp_path / "cut.pt")
    with pytest.raises(ValueError, match="does not exist"):
        load_checkpoint(tmp_path / "none.pt")
