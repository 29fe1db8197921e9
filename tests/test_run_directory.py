"""A run directory belongs to one run: resume refuses any change of configuration and any
artifact the run did not write, a second live process is refused, a crashed one blocks nothing,
and half-written temporary files are cleaned up."""

from __future__ import annotations

import json
import shutil
import signal
import subprocess
import sys
from pathlib import Path

import pytest
from train_helpers import TINY, run, run_pipeline

from torchrl_automaton.pipeline import RunDirectory, RunRecord, differences, digest
from torchrl_automaton.trainers import TeacherFile, load_checkpoint


@pytest.fixture(scope="module")
def finished(tmp_path_factory) -> Path:
    """A finished tiny run, with its student checkpoint."""
    out = tmp_path_factory.mktemp("finished") / "run"
    run_pipeline(out)
    return out


@pytest.fixture(scope="module")
def killed(finished, tmp_path_factory) -> Path:
    """The finished run as a run killed after its teacher, before its first student checkpoint."""
    out = tmp_path_factory.mktemp("killed") / "run"
    shutil.copytree(finished, out)
    for name in ("summary.json", "timings.json", "student.pt", "student_metrics.csv", "curves.png",
                 "student_checkpoint.pt"):
        (out / name).unlink()
    return out


def test_resume_refuses_another_configuration_and_names_every_field(killed, tmp_path):
    out = tmp_path / "run"
    shutil.copytree(killed, out)
    with pytest.raises(ValueError, match="cannot resume") as info:
        run_pipeline(out, "resume=true", "seed=5", "dataset.episodes=500", "env.teacher_frames=4096")
    for field in ("config.seed: 0 → 5", "config.dataset.episodes: 1500 → 500",
                  "config.env.teacher_frames: 2048 → 4096"):
        assert field in str(info.value)
    assert not (out / "summary.json").exists()  # nothing was written with the values never used


def test_resume_of_a_finished_run_refuses_changed_values_and_keeps_its_summary(killed, tmp_path):
    out = tmp_path / "run"
    shutil.copytree(killed, out)
    summary = run_pipeline(out, "resume=true")  # the same run goes on from its teacher to the end
    assert summary["student"]["frames"] == 2048
    before = (out / "summary.json").read_bytes()
    with pytest.raises(ValueError, match=r"distill_rho: 0\.99 → 0\.5.*reward\.shaping: True → False"):
        run_pipeline(out, "resume=true", "distill_rho=0.5", "reward.shaping=false")
    assert (out / "summary.json").read_bytes() == before


def test_resume_reads_a_run_json_of_the_layout_before_the_reward_and_algorithm_nodes(killed, tmp_path):
    out = tmp_path / "run"
    shutil.copytree(killed, out)
    record = RunRecord.load(out / "run.json")
    config = record.identity["config"]
    reward = config.pop("reward")  # then: the reward's coefficients in env, every algorithm's fields in algo
    config["env"] |= {"step_cost": reward["step_cost"], "shaping": reward["shaping"],
                      "shaping_scale": reward["shaping_scale"]}
    config["algo"] |= {"noise_sigma_init": 0.5, "policy_delay": 2}
    record.save(out / "run.json")
    assert run_pipeline(out, "resume=true")["student"]["frames"] == 2048
    config["env"]["step_cost"] = 0.5  # a value that differs still refuses
    record.save(out / "run.json")
    with pytest.raises(ValueError, match=r"config\.reward\.step_cost: 0\.5 → 0\.01"):
        run_pipeline(out, "resume=true")


def test_resume_reuses_only_the_artifacts_the_run_wrote(killed, tmp_path):
    out = tmp_path / "run"
    shutil.copytree(killed, out)
    (out / "dfa.json").write_text((out / "dfa.json").read_text().replace('"dead": [', '"dead": [ '))
    with pytest.raises(ValueError, match="dfa.json changed since this run wrote it"):
        run_pipeline(out, "resume=true")
    record = RunRecord.load(out / "run.json")
    del record.artifacts["dfa.json"]
    record.save(out / "run.json")
    with pytest.raises(ValueError, match="dfa.json was not written by this run"):
        run_pipeline(out, "resume=true")


def test_resume_without_a_run_record_refuses_a_directory_with_artifacts(killed, tmp_path):
    out = tmp_path / "run"
    shutil.copytree(killed, out)
    (out / "run.json").unlink()
    with pytest.raises(ValueError, match="no run.json"):
        run_pipeline(out, "resume=true")


def test_a_stage_reused_from_another_run_is_recorded_with_its_hash_and_skip_done_tells_it_apart(killed, tmp_path):
    out = tmp_path / "reuse"
    summary = run_pipeline(out, f"dataset_path={killed / 'dataset'}", "stop_after=rpni")
    reused = {"path": str(killed / "dataset"), "sha256": digest(killed / "dataset")}
    assert summary["inputs"] == {"dataset_path": reused}
    assert json.loads((out / "summary.json").read_text())["inputs"] == summary["inputs"]
    # the same config without the reused dataset is another run: skip_done does not skip it
    before = (out / "summary.json").stat().st_mtime_ns
    run_pipeline(out, "stop_after=rpni", "skip_done=true", "overwrite=true")
    assert (out / "summary.json").stat().st_mtime_ns != before
    assert "inputs" not in json.loads((out / "summary.json").read_text())


def test_a_second_live_process_is_refused_and_a_crashed_one_blocks_nothing(tmp_path):
    out = tmp_path / "run"
    holder = subprocess.Popen([sys.executable, "-c", (
        "import sys, time\nfrom torchrl_automaton.pipeline import RunDirectory\n"
        f"held = RunDirectory({str(out)!r}).__enter__()\nprint('held', flush=True)\ntime.sleep(120)")],
        stdout=subprocess.PIPE, text=True)
    try:
        assert holder.stdout.readline().strip() == "held"
        with pytest.raises(RuntimeError, match=r"another process \(pid \d+"):
            RunDirectory(out).__enter__()
        result = run(*TINY, "stop_after=collect", f"hydra.run.dir={out}", check=False)
        assert result.returncode != 0 and "another process" in result.stderr
        assert not (out / "dataset").exists()
    finally:
        holder.send_signal(signal.SIGKILL)
        holder.wait()
    with RunDirectory(out):  # the kernel dropped the dead process's lock
        pass


def test_entering_removes_the_temporary_files_a_killed_write_left(tmp_path):
    (tmp_path / ".student_checkpoint.pt.x1y2.tmp").write_bytes(b"\0" * 4096)
    (tmp_path / ".dataset.abc.tmp" / "data").mkdir(parents=True)
    (tmp_path / ".dataset.abc.old").mkdir()
    (tmp_path / "student_checkpoint.pt").write_bytes(b"kept")
    with RunDirectory(tmp_path):
        left = sorted(p.name for p in tmp_path.iterdir())
    assert left == [".lock", "student_checkpoint.pt"]


def test_differences_names_nested_fields_added_and_removed():
    assert differences({"a": {"b": 1, "c": 2}, "d": 3}, {"a": {"b": 1, "c": 4}, "e": 5}) == [
        "a.c: 2 → 4", "d: 3 → (absent)", "e: (absent) → 5"]
    assert differences({"a": [1, 2]}, {"a": [1, 2]}) == []


def test_run_record_refuses_foreign_and_corrupt_files(tmp_path):
    (tmp_path / "run.json").write_text('{"format": "other"}')
    with pytest.raises(ValueError, match="not a run record"):
        RunRecord.load(tmp_path / "run.json")
    (tmp_path / "run.json").write_bytes(b"\xff\xfe")
    with pytest.raises(ValueError, match="not readable JSON"):
        RunRecord.load(tmp_path / "run.json")
    (tmp_path / "run.json").write_text('{"format": "torchrl_automaton.run", "version": 1, "identity": {}, '
                                       '"artifacts": {"dfa.json": 3}}')
    with pytest.raises(ValueError, match="corrupt"):
        RunRecord.load(tmp_path / "run.json")


@pytest.fixture(scope="module")
def other(tmp_path_factory) -> Path:
    """A finished tiny run of another configuration (fewer offline episodes)."""
    out = tmp_path_factory.mktemp("other") / "run"
    run_pipeline(out, "dataset.episodes=1400")
    return out


def interrupted(finished: Path, tmp_path: Path) -> Path:
    """A copy of the finished run as a run killed during its student stage looks."""
    out = tmp_path / "run"
    shutil.copytree(finished, out, symlinks=True)
    (out / "summary.json").unlink()
    return out


def test_a_lock_that_is_a_symlink_is_refused_and_its_target_kept(tmp_path):
    target = tmp_path / "precious.txt"
    target.write_text("keep me")
    (tmp_path / "run").mkdir()
    (tmp_path / "run" / ".lock").symlink_to(target)
    with pytest.raises(ValueError, match=r"\.lock is a symbolic link"):
        RunDirectory(tmp_path / "run").__enter__()
    assert target.read_text() == "keep me"


@pytest.mark.parametrize("name", ["dfa.dot", "automaton_q.txt", "logs"])
def test_a_run_directory_holding_a_symlink_is_refused_before_anything_is_written(finished, tmp_path, name):
    out = interrupted(finished, tmp_path)
    target = tmp_path / "precious"
    target.write_text("keep me")
    shutil.rmtree(out / name) if (out / name).is_dir() else (out / name).unlink()
    (out / name).symlink_to(target)
    before = (out / "run.json").read_bytes()
    with pytest.raises(ValueError, match=f"holds symbolic links \\({out / name}\\)"):
        run_pipeline(out, "resume=true")
    assert target.read_text() == "keep me" and (out / "run.json").read_bytes() == before
    assert not (out / "summary.json").exists()
    with RunDirectory(tmp_path / "elsewhere"):  # the lock it took was given back
        pass


def test_every_artifact_replaces_a_link_instead_of_writing_through_it(finished, tmp_path, monkeypatch):
    # Past the refusal (as if a link appeared after the run had started), a write still never
    # follows a link: every artifact is written by a rename over it.
    import torchrl_automaton.pipeline.run_dir as run_dir

    monkeypatch.setattr(run_dir, "symbolic_links", lambda folder: [], raising=False)
    out = interrupted(finished, tmp_path)
    targets = {}
    for name in ("dfa.dot", "automaton_q.txt", "teacher_metrics.csv", "student_metrics.csv"):
        targets[name] = tmp_path / f"precious-{name}"
        targets[name].write_text("keep me")
        (out / name).unlink()
        (out / name).symlink_to(targets[name])
    run_pipeline(out, "resume=true")
    for name, target in targets.items():
        assert target.read_text() == "keep me", name
        assert not (out / name).is_symlink() and (out / name).read_bytes() == (finished / name).read_bytes(), name


def test_a_fresh_run_in_another_runs_directory_is_refused_unless_overwrite(finished, tmp_path):
    out = tmp_path / "run"
    shutil.copytree(finished, out)
    before = {name: (out / name).read_bytes() for name in ("summary.json", "run.json", "teacher.pt")}
    with pytest.raises(ValueError, match=r"holds another run's artifacts .*config\.dataset\.episodes: 1500 → 1400.*"
                                         r"overwrite=true"):
        run_pipeline(out, "dataset.episodes=1400")
    assert {name: (out / name).read_bytes() for name in before} == before
    with pytest.raises(ValueError, match="overwrite=true and resume=true contradict"):
        run_pipeline(out, "dataset.episodes=1400", "overwrite=true", "resume=true")
    # With overwrite, nothing of the old run stays beside the new one's files (a stop_after run
    # writes fewer); what is not a run's artifact stays.
    (out / "notes.txt").write_text("mine")
    (out / ".hydra").mkdir()
    summary = run_pipeline(out, "dataset.episodes=1400", "stop_after=rpni", "overwrite=true")
    assert summary["dataset"]["episodes"] == 1400 and "student" not in summary
    left = sorted(p.name for p in out.iterdir())
    assert left == [".hydra", ".lock", "dataset", "dataset_summary.json", "dfa.dot", "dfa.json", "dfa.png",
                    "notes.txt", "run.json", "summary.json", "timings.json"]
    # the same run again (stop_after is not part of what a run is) needs no overwrite
    assert run_pipeline(out, "dataset.episodes=1400", "stop_after=collect")["dataset"] == summary["dataset"]
    assert not (out / "dfa.json").exists()


def test_overwrite_removes_nothing_when_an_input_is_refused(finished, tmp_path):
    out = tmp_path / "run"
    shutil.copytree(finished, out)
    (tmp_path / "dfa.json").write_text("not json")
    before = sorted(p.name for p in out.iterdir())
    with pytest.raises(ValueError, match=r"dfa_path=.*dfa\.json"):
        run_pipeline(out, "overwrite=true", f"dfa_path={tmp_path / 'dfa.json'}")
    assert sorted(p.name for p in out.iterdir()) == before
    assert (out / "run.json").read_bytes() == (finished / "run.json").read_bytes()


def test_a_directory_with_artifacts_but_no_run_record_needs_overwrite_for_a_fresh_run(tmp_path):
    out = tmp_path / "run"
    out.mkdir()
    (out / "summary.json").write_text("{}")
    with pytest.raises(ValueError, match=r"holds another run's artifacts \(summary\.json; there is no run\.json"):
        run_pipeline(out, "stop_after=collect")
    assert (out / "summary.json").read_text() == "{}"


def test_a_fresh_run_removes_the_old_checkpoint_so_resume_does_not_pick_it_up(finished, other, tmp_path):
    out = tmp_path / "run"
    shutil.copytree(finished, out)
    run_pipeline(out, "dataset.episodes=1400", "stop_after=teacher", "overwrite=true")
    assert not (out / "student_checkpoint.pt").exists() and not (out / "student.pt").exists()
    run_pipeline(out, "dataset.episodes=1400", "resume=true")
    # the student trained from this run's teacher, as the uninterrupted run of this config did
    assert (out / "student_metrics.csv").read_bytes() == (other / "student_metrics.csv").read_bytes()
    assert (out / "student.pt").read_bytes() == (other / "student.pt").read_bytes()


def flip_a_byte_in_the_largest_tensor(path: Path) -> None:
    """One byte flipped in the data of the checkpoint's largest tensor (torch still reads it)."""
    import zipfile

    with zipfile.ZipFile(path) as archive:
        info = max(archive.infolist(), key=lambda i: i.file_size)
    blob = bytearray(path.read_bytes())
    name_length, extra_length = int.from_bytes(blob[info.header_offset + 26:info.header_offset + 28], "little"), \
        int.from_bytes(blob[info.header_offset + 28:info.header_offset + 30], "little")
    at = info.header_offset + 30 + name_length + extra_length + info.file_size // 2
    blob[at] ^= 0x40
    path.write_bytes(bytes(blob))


def test_a_flipped_byte_in_the_checkpoint_is_refused_on_resume(finished, tmp_path):
    out = interrupted(finished, tmp_path)
    record = RunRecord.load(out / "run.json")
    assert record.artifacts["student_checkpoint.pt"] == digest(out / "student_checkpoint.pt")
    flip_a_byte_in_the_largest_tensor(out / "student_checkpoint.pt")
    load_checkpoint(out / "student_checkpoint.pt")  # still a readable checkpoint
    with pytest.raises(ValueError, match="student_checkpoint.pt changed since this run wrote it"):
        run_pipeline(out, "resume=true")
    assert not (out / "summary.json").exists()


def test_a_kill_between_recording_and_replacing_the_checkpoint_still_resumes(tmp_path):
    (tmp_path / "student_checkpoint.pt").write_bytes(b"on disk")
    record = RunRecord({}, {"student_checkpoint.pt": "0" * 64},
                       replacing={"student_checkpoint.pt": digest(tmp_path / "student_checkpoint.pt")})
    record.save(tmp_path / "run.json")
    again = RunRecord.load(tmp_path / "run.json")
    assert again.verified(tmp_path, "student_checkpoint.pt")  # the file on disk is the one being replaced
    assert again.artifacts == {"student_checkpoint.pt": digest(tmp_path / "student_checkpoint.pt")}
    assert again.replacing == {}
    (tmp_path / "student_checkpoint.pt").write_bytes(b"another")
    with pytest.raises(ValueError, match="changed since this run wrote it"):
        RunRecord.load(tmp_path / "run.json").verified(tmp_path, "student_checkpoint.pt")


def test_a_checkpoint_of_another_run_is_refused_even_with_its_digest_recorded(finished, other, tmp_path):
    out = interrupted(finished, tmp_path)
    shutil.copy(other / "student_checkpoint.pt", out / "student_checkpoint.pt")
    with pytest.raises(ValueError, match="student_checkpoint.pt changed since this run wrote it"):
        run_pipeline(out, "resume=true")
    record = RunRecord.load(out / "run.json")
    record.artifacts["student_checkpoint.pt"] = digest(out / "student_checkpoint.pt")
    record.save(out / "run.json")
    # its identity names the other run's inputs: the dataset, DFA and teacher it was trained from
    with pytest.raises(ValueError, match=rf"trained from another run's inputs \(dataset: '{digest(other / 'dataset')}'"
                                         rf" → '{digest(finished / 'dataset')}'"):
        run_pipeline(out, "resume=true")
    identity = load_checkpoint(finished / "student_checkpoint.pt")["identity"]
    assert {k: identity[k] for k in ("dataset", "dfa.json", "teacher.pt")} == {
        name: digest(finished / name) for name in ("dataset", "dfa.json", "teacher.pt")}


def test_a_teacher_is_reused_only_with_the_dataset_it_was_trained_from(finished, other, tmp_path):
    assert TeacherFile.load(finished / "teacher.pt").sources == {"dataset": digest(finished / "dataset")}
    out = interrupted(finished, tmp_path)
    shutil.rmtree(out / "dataset")
    shutil.copytree(other / "dataset", out / "dataset")
    record = RunRecord.load(out / "run.json")
    record.artifacts["dataset"] = digest(out / "dataset")  # the digest rewritten to match
    record.save(out / "run.json")
    with pytest.raises(ValueError, match="teacher.pt was trained from another dataset than this run's"):
        run_pipeline(out, "resume=true")


def test_a_run_resumed_under_other_code_records_both_versions(finished, tmp_path):
    assert "resumed_from_code" not in json.loads((finished / "summary.json").read_text())
    out = interrupted(finished, tmp_path)
    record = RunRecord.load(out / "run.json")
    earlier = {"commit": "0" * 40, "modified": False}
    record.code = [earlier]  # as the attempt that was killed, under another commit, recorded it
    record.save(out / "run.json")
    summary = run_pipeline(out, "resume=true")
    assert summary["resumed_from_code"] == [earlier] and summary["code"] != earlier
    assert json.loads((out / "summary.json").read_text())["resumed_from_code"] == [earlier]
    assert RunRecord.load(out / "run.json").code == [earlier, summary["code"]]
