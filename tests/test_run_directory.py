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


@pytest.fixture(scope="module")
def killed(tmp_path_factory) -> Path:
    """A run that stopped after its teacher, as a run killed during the student stage looks."""
    out = tmp_path_factory.mktemp("killed") / "run"
    run_pipeline(out, "stop_after=teacher")
    (out / "summary.json").unlink()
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
    run_pipeline(out, "stop_after=rpni", "skip_done=true")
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
