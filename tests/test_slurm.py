"""Sweeps through Hydra's ``submitit_slurm`` launcher on a real single-node SLURM cluster
(``scripts/local_slurm.sh``): the runs equal the basic launcher's, the report reads the sweep,
``skip_done`` relaunches only what is missing, and a requeued job continues its run from the
student checkpoint (``torchrl_automaton.pipeline.resume_on_restart``).

The cluster tests are ``slow`` (``pytest -m slow tests/test_slurm.py``, a few minutes). They
need root and Debian's ``slurm-wlm`` and ``munge`` (installed when missing); where they cannot
be had the tests skip and say why."""

from __future__ import annotations

import json
import os
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest
import torch
from tensordict import TensorDict
from tensordict.nn import TensorDictParams
from train_helpers import ROOT, SCRIPT, TINY, read_csv, run

from torchrl_automaton.pipeline import HOLD, RunRecord, exits_kept, restart_count, resume_on_restart
from torchrl_automaton.trainers import load_checkpoint

CLUSTER = ROOT / "scripts" / "local_slurm.sh"
SLURM = ("--multirun", "hydra/launcher=submitit_slurm", "hydra.launcher.partition=debug",
         "hydra.launcher.cpus_per_task=1", "hydra.launcher.mem_gb=2", "hydra.launcher.timeout_min=15")
UNAVAILABLE = 3  # local_slurm.sh's exit status where SLURM cannot be installed or run here


def free_port_pair() -> int:
    """A port p with p and p + 1 free (slurmctld's and slurmd's)."""
    for _ in range(100):
        with socket.socket() as probe:
            probe.bind(("127.0.0.1", 0))
            port = probe.getsockname()[1]
        if port < 65535:
            try:
                with socket.socket() as a, socket.socket() as b:
                    a.bind(("127.0.0.1", port))
                    b.bind(("127.0.0.1", port + 1))
                return port
            except OSError:
                continue
    raise RuntimeError("no two consecutive free ports")


@pytest.fixture(scope="module")
def cluster(tmp_path_factory):
    """A single-node cluster of its own (state, ports, munge key); yields the environment that
    reaches it. Stopping it must leave none of its daemons running."""
    folder = tmp_path_factory.mktemp("cluster")
    env = {**os.environ, "LOCAL_SLURM_DIR": str(folder), "LOCAL_SLURM_PORT": str(free_port_pair())}
    started = subprocess.run(["bash", str(CLUSTER), "start"], env=env, capture_output=True, text=True, timeout=900)
    if started.returncode == UNAVAILABLE:
        pytest.skip(f"no SLURM cluster can be started here: {started.stderr.strip()}")
    pids = {name: int((folder / f"{name}.pid").read_text()) for name in ("slurmctld", "slurmd", "munge/munged")
            if (folder / f"{name}.pid").exists()}
    try:
        assert started.returncode == 0, f"local_slurm.sh start failed:\n{started.stderr[-3000:]}"
        assert started.stdout.strip() == f"export SLURM_CONF={folder / 'slurm.conf'}"
        yield {**env, "SLURM_CONF": str(folder / "slurm.conf")}
    finally:
        stopped = subprocess.run(["bash", str(CLUSTER), "stop"], env=env, capture_output=True, text=True, timeout=300)
        assert stopped.returncode == 0, stopped.stderr
        alive = []
        for name, pid in pids.items():
            try:
                os.kill(pid, 0)
                alive.append(f"{name} (pid {pid})")
            except ProcessLookupError:
                pass
        assert not alive, f"local_slurm.sh stop left {alive} running"


def launch(env: dict, *overrides: str, timeout: int = 900) -> subprocess.CompletedProcess:
    result = subprocess.run([sys.executable, str(SCRIPT), *overrides], cwd=ROOT, env=env, capture_output=True,
                            text=True, timeout=timeout)
    assert result.returncode == 0, f"train.py {' '.join(overrides)} failed:\n{result.stdout[-3000:]}\n" \
                                   f"{result.stderr[-3000:]}"
    return result


def squeue(env: dict, *args: str) -> str:
    return subprocess.run(["squeue", "-h", *args], env=env, capture_output=True, text=True, check=True,
                          timeout=60).stdout.strip()


def first_attempt(out: Path) -> dict[str, object]:
    """What a restart must reuse: the dataset's and the teacher's files untouched (modification
    times), the DFA and the run record with the same content."""
    kept = {str(p.relative_to(out)): p.stat().st_mtime_ns for p in [*(out / "dataset").rglob("*"), out / "teacher.pt"]}
    record = RunRecord.load(out / "run.json")
    record.artifacts.pop("student_checkpoint.pt")
    return {**kept, "dfa.json": (out / "dfa.json").read_bytes(), "run.json": (record.identity, record.artifacts)}


def tail(log) -> str:
    log.flush()
    return Path(log.name).read_text()[-3000:]


def wait_for(condition, what: str, seconds: float = 600):
    deadline = time.monotonic() + seconds
    while time.monotonic() < deadline:
        value = condition()
        if value:
            return value
        time.sleep(0.5)
    raise AssertionError(f"gave up waiting for {what} after {seconds:.0f} s")


def test_restart_count_reads_slurms_variable(tmp_path):
    assert restart_count({}) == 0 and restart_count({"SLURM_RESTART_COUNT": "3"}) == 3
    for bad in ("one", "-1"):
        with pytest.raises(ValueError, match="SLURM_RESTART_COUNT"):
            restart_count({"SLURM_RESTART_COUNT": bad})
    (tmp_path / "run.json").write_text("{}")
    assert resume_on_restart(True, tmp_path / "elsewhere", {})  # asked for: resume's own checks apply
    assert not resume_on_restart(False, tmp_path, {})            # not a restart
    assert not resume_on_restart(False, tmp_path / "fresh", {"SLURM_RESTART_COUNT": "1"})  # restarted before run.json
    assert resume_on_restart(False, tmp_path, {"SLURM_RESTART_COUNT": "1"})


def test_an_exit_inside_torchrls_loss_stays_an_exit():
    # submitit's sys.exit after a timeout requeue can land inside torchrl's DQN loss, in
    # tensordict's to_module context, whose __exit__ turns it into a RuntimeError (tensordict
    # 0.15): Hydra would then record a failed run. exits_kept (around pipeline.run's stages)
    # gives the exit back.
    module = torch.nn.Linear(2, 2)
    params = TensorDictParams(TensorDict.from_module(module))
    with pytest.raises(SystemExit) as info:
        with exits_kept(), params.to_module(module, preserve_module_state=False):
            sys.exit(-1)
    assert info.value.code == -1
    with pytest.raises(KeyboardInterrupt):
        with exits_kept(), params.to_module(module, preserve_module_state=False):
            raise KeyboardInterrupt
    with pytest.raises(ValueError, match="other errors"):  # anything else passes unchanged
        with exits_kept(), params.to_module(module, preserve_module_state=False):
            raise ValueError("other errors")


@pytest.mark.slow
def test_submitit_slurm_sweep_equals_the_basic_launcher(cluster, tmp_path):
    slurm, basic = tmp_path / "slurm", tmp_path / "basic"
    # skip_done=true from the first launch: it is part of the run directories' names
    sweep = (*TINY, "seed=0,1", "distill=true,false", "skip_done=true")
    # SUBMITIT_LOG_LEVEL=ERROR: without accounting every sacct poll fails and warns (docs/experiments.md)
    quiet = {**cluster, "SUBMITIT_LOG_LEVEL": "ERROR"}
    start = time.monotonic()
    launched = launch(quiet, *SLURM, *sweep, f"hydra.sweep.dir={slurm}")
    print(f"submitit_slurm sweep of 4 runs: {time.monotonic() - start:.0f} s wall clock")  # pytest -s shows it
    assert "Bypassing sacct error" not in launched.stdout + launched.stderr
    run("--multirun", *sweep, f"hydra.sweep.dir={basic}")

    names = sorted(p.parent.name for p in basic.glob("*/summary.json"))
    assert len(names) == 4 and sorted(p.parent.name for p in slurm.glob("*/summary.json")) == names
    for name in names:
        # Same code, config and seed: identical figures, evaluations and run record. What differs
        # is where and how long: timings.json, train.log, .hydra/hydra.yaml (the launcher), logs/.
        for artifact in ("summary.json", "student_metrics.csv", "run.json", "dfa.json"):
            assert (slurm / name / artifact).read_bytes() == (basic / name / artifact).read_bytes(), (name, artifact)
    assert len(list((slurm / ".submitit").glob("*_*/*_log.out"))) == 4  # four array tasks ran

    table = subprocess.run([sys.executable, str(ROOT / "experiments" / "report.py"), str(slurm)], cwd=ROOT,
                           capture_output=True, text=True, check=True).stdout
    for method in ("distill", "no_distill"):
        assert f"| dungeon_quest | qlearning | {method} | 2 |" in table

    # A relaunched sweep with skip_done=true redoes only the run whose summary.json is missing.
    missing = next(name for name in names if "distill=False" in name and "seed=1" in name)
    (slurm / missing / "summary.json").unlink()
    kept = {name: (slurm / name / "summary.json").stat().st_mtime_ns for name in names if name != missing}
    launch(quiet, *SLURM, *sweep, f"hydra.sweep.dir={slurm}")
    logs = "".join(p.read_text() for p in (slurm / ".submitit").glob("*_*/*_log.out"))
    assert logs.count("skip_done: ") == 3 and len(list((slurm / ".submitit").glob("*_*/*_log.out"))) == 8
    assert {name: (slurm / name / "summary.json").stat().st_mtime_ns for name in kept} == kept
    assert (slurm / missing / "summary.json").read_bytes() == (basic / missing / "summary.json").read_bytes()


@pytest.mark.slow
def test_a_requeued_job_continues_from_its_student_checkpoint(cluster, tmp_path):
    frames = 8000
    overrides = (*(o for o in TINY if not o.startswith("env.frames.")), f"env.frames.qlearning={frames}",
                 "algo.batch_size=1", "checkpoint_every=1024")  # online: one gradient step per frame
    plain_log, sweep_log = open(tmp_path / "plain.log", "w"), open(tmp_path / "sweep.log", "w")
    plain = subprocess.Popen([sys.executable, str(SCRIPT), *overrides, f"hydra.run.dir={tmp_path / 'plain'}"],
                             cwd=ROOT, stdout=plain_log, stderr=subprocess.STDOUT)
    out = tmp_path / "sweep" / "run"
    # The job waits after its first student checkpoint while this file exists
    # (pipeline.hold_after_checkpoint): it is requeued mid-student by construction, however fast
    # the student is.
    hold = tmp_path / "hold"
    hold.touch()
    start = time.monotonic()
    sweep = subprocess.Popen([sys.executable, str(SCRIPT), *SLURM, *overrides, f"hydra.sweep.dir={out.parent}",
                              "hydra.sweep.subdir=run"], cwd=ROOT,
                             env={**cluster, "SUBMITIT_LOG_LEVEL": "ERROR", HOLD: str(hold)},
                             stdout=sweep_log, stderr=subprocess.STDOUT)
    try:
        def holding() -> bool:
            logs = "".join(p.read_text() for p in (out.parent / ".submitit").rglob("*_log.out"))
            return f"holding after {out / 'student_checkpoint.pt'}" in logs or sweep.poll() is not None

        wait_for(holding, "the job to hold after its first student checkpoint")
        assert sweep.poll() is None, f"the sweep ended before the student's first checkpoint:\n{tail(sweep_log)}"
        job = squeue(cluster, "-o", "%i")
        assert job and "\n" not in job, f"expected one job, squeue says {job!r}"
        subprocess.run(["scontrol", "requeue", job], env=cluster, check=True, timeout=60)
        # Pending again once its processes have ended: the checkpoint is what the restart starts from.
        wait_for(lambda: squeue(cluster, "-j", job, "-o", "%T") == "PENDING", "the requeued job to be pending")
        killed_at = load_checkpoint(out / "student_checkpoint.pt")["counters"]
        written = first_attempt(out)
        hold.unlink()  # the restarted job does not wait
        # SLURM holds a requeued job back for a while (its BeginTime); let it start now.
        subprocess.run(["scontrol", "update", f"jobid={job}", "StartTime=now"], env=cluster, check=True, timeout=60)
        assert sweep.wait(timeout=900) == 0, tail(sweep_log)
        print(f"requeued run of {frames} student frames: {time.monotonic() - start:.0f} s wall clock")
        assert plain.wait(timeout=900) == 0, tail(plain_log)
    finally:
        for process in (plain, sweep):
            if process.poll() is None:
                process.kill()
                process.wait()
        plain_log.close()
        sweep_log.close()

    assert killed_at["frames"] == 1024, f"requeued at {killed_at['frames']} frames, not at the first checkpoint"
    # It did not start over: the first attempt's dataset and teacher are reused, not redone (the
    # DFA and the run record are written again, with the same content but for the student
    # checkpoint's digest, which the restart's checkpoints replace).
    assert first_attempt(out) == written
    rows, uninterrupted = read_csv(out / "student_metrics.csv"), read_csv(tmp_path / "plain" / "student_metrics.csv")
    # The same evaluation frames as the uninterrupted run: none lost, none repeated.
    assert [r["frames"] for r in rows] == [r["frames"] for r in uninterrupted]
    assert all(r["grad_steps"] == r["frames"] for r in rows)  # online Q-learning: one step per frame, none redone
    # Up to the checkpoint the evaluations are the first attempt's, which are the uninterrupted run's.
    before = [r for r in rows if r["frames"] <= killed_at["frames"]]
    assert before == killed_at["metrics"] == uninterrupted[:len(before)]
    after = [(r, u) for r, u in zip(rows, uninterrupted) if r["frames"] > killed_at["frames"]]
    tables = [torch.load(path / "student.pt", weights_only=True)["loss"] for path in (out, tmp_path / "plain")]
    same_table = all(torch.equal(tables[0][k], tables[1][k]) for k in tables[1])
    print(f"requeued at {killed_at['frames']} of {frames} frames; of the {len(after)} evaluations after it, "
          f"{sum(r != u for r, u in after)} differ from the uninterrupted run's; final student state "
          f"{'equal to' if same_table else 'different from'} the uninterrupted run's (resume reseeds the env)")
    summary = json.loads((out / "summary.json").read_text())
    expected = json.loads((tmp_path / "plain" / "summary.json").read_text())
    assert summary["student"]["frames"] == frames and summary["config"] == expected["config"]
    assert {k: summary[k] for k in ("dataset", "dfa", "teacher")} == {k: expected[k] for k in ("dataset", "dfa",
                                                                                              "teacher")}
    job_logs = "".join(p.read_text() for p in (out.parent / ".submitit").rglob("*_log.out"))
    assert "SLURM restarted job" in job_logs and "(1 restart)" in job_logs, job_logs[-3000:]
