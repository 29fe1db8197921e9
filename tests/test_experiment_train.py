"""``experiments/train.py``, run as a user runs it: every artifact, reproducibility, schema
errors, kill-and-resume, and sweeps with the basic, joblib and submitit_local launchers."""

from __future__ import annotations

import csv
import dataclasses
import json
import os
import re
import signal
import subprocess
import sys
from pathlib import Path

import pytest
import torch
from omegaconf import OmegaConf
from train_helpers import ROOT, SCRIPT, TINY, compose, error_text, read_csv, run

from torchrl_automaton.automata import DFA
from torchrl_automaton.data import OfflineDataset
from torchrl_automaton.objectives import AutomatonQ
from torchrl_automaton.pipeline import HOLD, code_version, curve_figures, digest, make_logger
from torchrl_automaton.pipeline.artifacts import Student
from torchrl_automaton.pipeline.config import Config, check, run_identity, same_run
from torchrl_automaton.pipeline.run import schema_defaults
from torchrl_automaton.surrogate import TransitionModel, success_probability
from torchrl_automaton.trainers import TeacherFile, load_checkpoint


@pytest.fixture(scope="module")
def tiny_run(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("tiny") / "run"
    run(*TINY, f"hydra.run.dir={out}")
    return out


def test_whole_pipeline_writes_every_artifact_and_is_reproducible(tiny_run, tmp_path):
    out = tiny_run
    run(*TINY, f"hydra.run.dir={tmp_path / 'again'}")
    summary = json.loads((out / "summary.json").read_text())
    assert summary == json.loads((tmp_path / "again" / "summary.json").read_text())  # same seed ⇒ same file
    assert summary["code"] == code_version()  # this checkout's commit

    dataset = OfflineDataset.load(out / "dataset")
    assert dataset.num_episodes == 1500 == json.loads((out / "dataset_summary.json").read_text())["episodes"]
    dfa = DFA.load(out / "dfa.json")
    assert summary["dfa"] == {"states": dfa.num_states, "true_states": 8, "equivalent_to_truth": True,
                              "counterexample": None, "equivalent_on_feasible": True, "feasible_counterexample": None}
    assert (out / "dfa.dot").read_text().startswith("digraph")
    # the default transfer (lifted) reads the student's own 10×10 cells: φ_s the identity
    assert TransitionModel.load(out / "surrogate_model.pt").num_states == 100
    teacher = TeacherFile.load(out / "teacher.pt")
    automaton_q = AutomatonQ.load(out / "automaton_q.pt")
    assert torch.equal(teacher.automaton_q.q_avg, automaton_q.q_avg) and teacher.dfa == dfa
    assert automaton_q.num_states == dfa.num_states and int(automaton_q.counts.sum()) == 2048
    assert "Q_avg" in (out / "automaton_q.txt").read_text()
    # the teacher's exact success in the surrogate, its greedy table's, below what the surrogate allows
    model = TransitionModel.load(out / "surrogate_model.pt")
    assert torch.equal(teacher.table, teacher.loss["value_network_params.module.0.module.table"])
    success = success_probability(model, dfa, summary["surrogate"]["time_limit"], teacher.table.argmax(-1))
    exact = float(model.start_distribution() @ success[:, 0])
    assert summary["teacher"]["success_exact"] == round(exact, 4) == round(teacher.success["exact"], 4)
    assert 0.0 <= summary["teacher"]["success_exact"] <= summary["teacher"]["success_optimal"] <= 1.0
    student = torch.load(out / "student.pt", weights_only=True)
    # lifted: the plain loss from the teacher's start, at ε = eps_end
    assert student["config"]["baseline"] == "no_distill" and student["config"]["algo"] == "qlearning"
    assert student["config"]["eps_init"] == student["config"]["eps_end"] == summary["config"]["transfer_epsilon"]
    assert summary["config"]["transfer"] == "lifted" and summary["config"]["teacher_method"] == "planning"
    # the planned teacher (the default) has one greedy evaluation, the student a curve
    for name, last in (("teacher_metrics.csv", 0), ("student_metrics.csv", 2048)):
        rows = read_csv(out / name)
        assert rows[0]["frames"] == 0 and rows[-1]["frames"] == last
        assert {"success_rate", "reward_per_episode", "steps_per_episode", "reward_per_step"} <= set(rows[0])
    assert summary["teacher"]["success_exact"] == summary["teacher"]["success_optimal"]
    assert summary["student"]["frames"] == 2048
    assert summary["student"]["success_rate"] == read_csv(out / "student_metrics.csv")[-1]["success_rate"]
    for figure in ("dfa.png", "curves.png"):
        assert (out / figure).read_bytes()[:4] == b"\x89PNG", figure
    assert set(json.loads((out / "timings.json").read_text())) == {"collect", "rpni", "surrogate", "teacher",
                                                                  "student"}
    # the torchrl CSVLogger's own files
    assert (out / "logs" / "student" / "scalars" / "success_rate.csv").is_file()


def test_reuses_the_stages_of_an_earlier_run(tiny_run, tmp_path):
    first, second = tiny_run, tmp_path / "second"
    result = run(*TINY, f"dataset_path={first / 'dataset'}", f"dfa_path={first / 'dfa.json'}",
                 f"teacher_path={first / 'teacher.pt'}", f"hydra.run.dir={second}")
    assert "[teacher]" in result.stdout
    reused = json.loads((second / "summary.json").read_text())
    # the same numbers, and the provenance of every reused artifact: its path and content hash
    assert reused.pop("inputs") == {key: {"path": str(path), "sha256": digest(path)} for key, path in (
        ("dataset_path", first / "dataset"), ("dfa_path", first / "dfa.json"), ("teacher_path", first / "teacher.pt"))}
    assert json.loads((first / "summary.json").read_text()) == reused
    assert not (second / "dataset").exists()  # reused, not copied


def test_skip_done_skips_only_a_finished_run_of_the_same_config(tiny_run, tmp_path):
    done = tiny_run / "summary.json"
    before = done.stat().st_mtime_ns
    result = run(*TINY, "skip_done=true", f"hydra.run.dir={tiny_run}")
    assert "skip_done:" in result.stdout and "[student]" not in result.stdout
    assert done.stat().st_mtime_ns == before
    # another seed in the same directory is a different run: it trains and, with overwrite=true, replaces the summary
    other = tmp_path / "other"
    other.mkdir()
    (other / "summary.json").write_text(done.read_text())
    result = run(*TINY, "seed=1", "skip_done=true", "stop_after=rpni", "overwrite=true", f"hydra.run.dir={other}")
    assert "skip_done:" not in result.stdout
    assert json.loads((other / "summary.json").read_text())["config"]["seed"] == 1


def test_same_run_accepts_fields_added_since_only_at_their_default():
    default = {"algo": {"actor_penalty": 0.0, "lr": 1e-3}, "seed": 0}
    stored = {"algo": {"lr": 5e-4}, "seed": 3}
    assert same_run(stored, {"algo": {"lr": 5e-4, "actor_penalty": 0.0}, "seed": 3}, default)
    assert not same_run(stored, {"algo": {"lr": 5e-4, "actor_penalty": 0.1}, "seed": 3}, default)
    assert not same_run(stored, {"algo": {"lr": 1e-3, "actor_penalty": 0.0}, "seed": 3}, default)
    assert not same_run({**stored, "gone": 1}, {"algo": {"lr": 5e-4}, "seed": 3}, default)
    assert not same_run(stored, {"algo": {"lr": 5e-4}, "seed": 3, "new": 1}, default)  # no default known


def test_same_run_ignores_the_budgets_of_other_algos_but_not_its_own():
    stored = {"algo": {"algo": "qlearning", "total_frames": 60_000},
              "env": {"name": "dungeon_quest", "frames": {"qlearning": 60_000, "dqn": 100_000}}}
    raised = {**stored, "env": {**stored["env"], "frames": {"qlearning": 60_000, "dqn": 400_000}}}
    longer = {"algo": {"algo": "qlearning", "total_frames": 90_000},
              "env": {**stored["env"], "frames": {"qlearning": 90_000, "dqn": 100_000}}}

    def same(current):
        return same_run(run_identity(stored), run_identity(current), {})

    assert same(raised) and not same(longer)
    assert not same_run(stored, raised, {})  # what the identity leaves out
    assert run_identity(None) is None and run_identity({"seed": 1}) == {"seed": 1}


def test_the_teacher_method_is_part_of_a_runs_identity_only_when_it_distils():
    stored = {"distill": True, "env": {"name": "officeworld"}}  # made before teacher_method existed
    defaults = run_identity(json.loads(json.dumps(dataclasses.asdict(Config()))))

    def same(current):
        return same_run(run_identity(stored), run_identity(current), defaults)

    assert same({**stored, "teacher_method": "qlearning"})    # what those runs had
    assert not same({**stored, "teacher_method": "planning"})
    stored["distill"] = False
    assert same({**stored, "teacher_method": "planning"})     # no teacher: nothing to redo



def test_a_run_made_before_the_learner_option_is_the_same_run_only_with_rpni():
    current = OmegaConf.to_container(compose(*TINY, "automaton.learner=rpni"), resolve=True)
    stored = {k: v for k, v in current.items() if k != "automaton"}  # made before automaton.learner existed
    defaults = run_identity(json.loads(json.dumps(dataclasses.asdict(Config()))))
    assert same_run(run_identity(stored), run_identity(current), defaults)
    other = {**current, "automaton": {"learner": "edsm"}}
    assert not same_run(run_identity(stored), run_identity(other), defaults)
    assert not same_run(run_identity(current), run_identity(other), defaults)


def test_a_planned_teachers_identity_leaves_out_the_learned_teachers_schedule():
    # the teacher's update batch changed 1 → 64: value iteration never reads it, Q-learning does
    stored = {"distill": True, "teacher_method": "planning", "env": {"name": "officeworld"},
              "teacher": {"algo": "qlearning", "batch_size": 1, "lr": 0.5, "gamma": 0.99, "eps_end": 0.1}}
    today = {**stored, "teacher": {**stored["teacher"], "batch_size": 64}}
    assert same_run(run_identity(stored), run_identity(today), {})
    assert not same_run(run_identity(stored), run_identity({**today, "teacher": {**today["teacher"], "gamma": 0.9}}),
                        {})  # what planning reads
    learned = {**stored, "teacher_method": "qlearning"}
    assert not same_run(run_identity(learned), run_identity({**today, "teacher_method": "qlearning"}), {})


def test_a_config_stored_before_the_reward_and_algorithm_nodes_is_the_same_run():
    # Before: the product reward's coefficients sat in env (no shaping_scale before k existed,
    # accept/dead fixed at ±1) and every algo node held all 34 TrainConfig fields.
    current = OmegaConf.to_container(compose(*TINY, "reward.shaping_scale=1.0"), resolve=True)
    defaults = run_identity(json.loads(json.dumps(dataclasses.asdict(Config()))))
    reward = current["reward"]
    stored = {**{k: v for k, v in current.items() if k != "reward"},
              "env": {**current["env"], "step_cost": reward["step_cost"], "shaping": reward["shaping"]},
              "algo": {**current["algo"], "noise_sigma_init": 0.5, "double_dqn": False},
              "teacher": {**current["teacher"], "policy_delay": 2}}
    assert same_run(run_identity(stored), run_identity(current), defaults)
    today = OmegaConf.to_container(compose(*TINY), resolve=True)  # k = 0.9: not what the old run had
    assert not same_run(run_identity(stored), run_identity(today), defaults)
    changed = {**stored, "algo": {**stored["algo"], "eps_end": 0.5}}  # a field the algorithm reads
    assert not same_run(run_identity(changed), run_identity(current), defaults)


def test_a_field_of_the_algorithms_own_node_left_at_its_default_matches_a_run_made_before_it():
    current = OmegaConf.to_container(compose("env=dungeon_quest_continuous", "algo=td3"), resolve=True)
    stored = {**current, "algo": {k: v for k, v in current["algo"].items() if k != "ou_theta"}}
    defaults = run_identity(json.loads(json.dumps(schema_defaults(compose("algo=td3")))))
    assert same_run(run_identity(stored), run_identity(current), defaults)
    raised = {**current, "algo": {**current["algo"], "ou_theta": 0.3}}
    assert not same_run(run_identity(stored), run_identity(raised), defaults)


def test_a_teacherless_td3_run_made_before_the_actor_start_is_the_same_run():
    # conf/env_algo/dungeon_quest_continuous_td3.yaml gives today's (default: lifted) composition
    # algo.actor_start=clone and transfer_random_frames=0, which a run without a teacher never reads
    overrides = ("env=dungeon_quest_continuous", "algo=td3", "seed=0")
    defaults = run_identity(json.loads(json.dumps(schema_defaults(compose("algo=td3")))))
    for distill, baseline in ((False, "automaton"), (False, "crm"), (True, "automaton")):
        current = OmegaConf.to_container(compose(*overrides, f"distill={distill}", f"baseline={baseline}"),
                                         resolve=True)
        assert current["algo"]["actor_start"] == "clone" and current["transfer_random_frames"] == 0
        stored = {k: v for k, v in current.items() if k != "transfer_random_frames"}
        stored["algo"] = {k: v for k, v in current["algo"].items() if k != "actor_start"}
        stored["env"] = {**current["env"], "grid_shape": [5, 5]}
        # with a teacher, the old start (5×5, actor greedy on the critic, random frames) is another run
        assert same_run(run_identity(stored), run_identity(current), defaults) is (not distill)


def test_a_dqn_run_made_before_prior_steps_fitted_in_3000_and_is_another_run_with_a_teacher():
    defaults = run_identity(json.loads(json.dumps(schema_defaults(compose("algo=dqn")))))
    for distill in (False, True):
        current = OmegaConf.to_container(compose("env=officeworld", "algo=dqn", f"distill={distill}"), resolve=True)
        assert current["algo"]["prior_steps"] == 20000
        stored = {**current, "algo": {k: v for k, v in current["algo"].items() if k != "prior_steps"}}
        # a teacherless run fits no prior: the same run; with a teacher its 3,000-step start is not today's
        assert same_run(run_identity(stored), run_identity(current), defaults) is (not distill)
        at_3000 = {**current, "algo": {**current["algo"], "prior_steps": 3000}}
        assert same_run(run_identity(stored), run_identity(at_3000), defaults)


def test_baselines_skip_the_stages_they_do_not_need(tmp_path):
    run(*TINY, "baseline=qas", "distill=false", f"hydra.run.dir={tmp_path / 'qas'}")
    assert set(json.loads((tmp_path / "qas" / "timings.json").read_text())) == {"student"}
    run(*TINY, "distill=false", "dfa_source=ground_truth", f"hydra.run.dir={tmp_path / 'truth'}")
    assert set(json.loads((tmp_path / "truth" / "timings.json").read_text())) == {"student"}
    run(*TINY, "stop_after=surrogate", f"hydra.run.dir={tmp_path / 'half'}")
    assert (tmp_path / "half" / "surrogate_model.pt").is_file()
    assert not (tmp_path / "half" / "teacher.pt").exists() and "student" not in json.loads(
        (tmp_path / "half" / "summary.json").read_text())


@pytest.mark.parametrize("transfer", ["lifted", "paper"])
def test_td3_student_starts_from_the_teachers_critic_prior(tmp_path, transfer):
    # conf/env_algo/dungeon_quest_continuous_td3.yaml: lifted reads a 10×10 φ_s and clones the
    # teacher's actions into the actor; the paper's transfer keeps 5×5 and the actor greedy on the critic
    out = tmp_path / "td3"
    run("env=dungeon_quest_continuous", "algo=td3", f"transfer={transfer}", "dataset.episodes=300",
        "env.teacher_frames=1024", "env.frames.td3=1024", "algo.init_random_frames=512", "progress=false",
        f"hydra.run.dir={out}")
    summary = json.loads((out / "summary.json").read_text())
    prior = summary["critic_prior"]
    assert prior["states"] == summary["dataset"]["steps"]
    assert 0.0 <= prior["mse"] < 0.05
    if transfer == "lifted":
        assert 0.0 <= prior["actor_clone_mse"] < 1.0 and "actor_q" not in prior
    else:
        assert isinstance(prior["actor_q"], float) and "actor_clone_mse" not in prior
    teacher = TeacherFile.load(out / "teacher.pt")
    cells = 100 if transfer == "lifted" else 25
    assert teacher.table.shape == (cells, summary["dfa"]["states"], 4)  # cells × ω × 4 directions
    assert summary["config"]["algo"]["actor_start"] == ("clone" if transfer == "lifted" else "ascent")
    # the cloned start takes no uniform-random frames (transfer_random_frames=0); the paper's keeps algo's
    assert Student.load(out).config["init_random_frames"] == (0 if transfer == "lifted" else 512)
    # experiments/random_starts.py: the greedy student from random starts (docs/training.md)
    shown = subprocess.run([sys.executable, str(ROOT / "experiments" / "random_starts.py"), str(out), "--starts", "4"],
                           capture_output=True, text=True, check=True).stdout
    assert re.fullmatch(rf"{re.escape(str(out))}: (0|25|50|75|100)% of 4 random starts\n", shown), shown
    assert summary["config"]["algo"]["init_random_frames"] == 512
    assert summary["student"]["frames"] == 1024


TINY_DQN = ("algo=dqn", "dataset.episodes=1500", "surrogate.episodes=300", "env.teacher_frames=2048",
            "env.frames.dqn=1024", "algo.init_random_frames=512", "algo.prior_steps=1000", "progress=false")


def test_dqn_student_starts_from_the_lifted_table_only_when_asked(tmp_path):
    run("env=dungeon_quest", *TINY_DQN, f"hydra.run.dir={tmp_path / 'dq'}")
    summary = json.loads((tmp_path / "dq" / "summary.json").read_text())
    assert summary["q_prior"]["states"] == summary["dataset"]["steps"]
    assert 0.0 <= summary["q_prior"]["mse"] < 0.05 and 0.0 <= summary["q_prior"]["greedy_agreement"] <= 1.0
    run("env=dungeon_quest", *TINY_DQN, "transfer=paper", "distill_init=false",
        f"hydra.run.dir={tmp_path / 'dq_noinit'}")
    assert "q_prior" not in json.loads((tmp_path / "dq_noinit" / "summary.json").read_text())


@pytest.mark.slow  # two more DQN pipelines: ~1 minute
def test_a_dqn_student_has_no_prior_without_phi_s_and_none_with_advice(tmp_path):
    # OfficeWorld's surrogate is its teacher map, another map: no φ_s from the student's states to lift through
    run("env=officeworld", *TINY_DQN, "transfer=paper", f"hydra.run.dir={tmp_path / 'ow'}")
    assert "q_prior" not in json.loads((tmp_path / "ow" / "summary.json").read_text())
    # the advice student starts from its initialisation and gets the teacher's values as a potential
    run("env=dungeon_quest", *TINY_DQN, "transfer=advice", f"hydra.run.dir={tmp_path / 'dq_advice'}")
    advised = json.loads((tmp_path / "dq_advice" / "summary.json").read_text())
    assert "q_prior" not in advised and advised["advice"]["potential_max"] > advised["advice"]["potential_min"]


def test_curve_figures_count_exactly_90_percent_as_reached():
    metrics = [{"frames": f, "success_rate": s} for f, s in ((0, 0.0), (1000, 0.5), (2000, 0.9), (3000, 1.0))]
    figures = curve_figures(metrics)
    assert figures["frames_to_90"] == 2000  # "≥ 90% success": 0.9 itself reaches it
    # trapezoids: (0 + 0.5)/2 + (0.5 + 0.9)/2 + (0.9 + 1)/2 over three 1000-frame intervals
    assert figures["success_auc"] == pytest.approx((0.25 + 0.7 + 0.95) / 3)
    assert figures["success_rate"] == 1.0 and figures["frames"] == 3000  # the last evaluation's record
    assert curve_figures(metrics[:2])["frames_to_90"] is None
    assert curve_figures(metrics, threshold=0.5)["frames_to_90"] == 1000


def test_code_version_names_the_commit_and_whether_tracked_code_changed(tmp_path):
    assert code_version(tmp_path) == {"commit": None, "modified": None}  # not a git checkout

    def git(*args):
        return subprocess.run(["git", "-c", "user.name=t", "-c", "user.email=t@t", *args], cwd=tmp_path, check=True,
                              capture_output=True, text=True).stdout.strip()

    git("init", "-q")
    (tmp_path / "experiments").mkdir()
    (tmp_path / "experiments" / "train.py").write_text("a = 1\n")
    git("add", ".")
    git("commit", "-qm", "first")
    head = git("rev-parse", "HEAD")
    assert code_version(tmp_path) == {"commit": head, "modified": False}
    (tmp_path / "outputs.txt").write_text("an untracked run artifact\n")
    assert code_version(tmp_path)["modified"] is False
    (tmp_path / "experiments" / "train.py").write_text("a = 2\n")
    assert code_version(tmp_path) == {"commit": head, "modified": True}


def test_bad_config_on_the_command_line_fails_with_hydras_error(tmp_path):
    result = run("distill=maybe", f"hydra.run.dir={tmp_path}", check=False)
    assert result.returncode != 0
    assert "distill" in result.stderr and "maybe" in result.stderr
    assert "[collect]" not in result.stdout  # nothing ran


@pytest.mark.parametrize("override, message", [
    ("distill=maybe", "distill"),
    ("collapse_repeats=maybe", "collapse_repeats"),
    ("datset.episodes=3", "datset"),
    ("env=nowhere", "officeworld"),   # Hydra lists the valid choices
    ("algo=ppo", "qlearning"),
    ("dataset.episodes=many", "episodes"),
    ("algo.lr=fast", "lr"),
])
def test_bad_config_fails_in_hydra(override, message):
    from hydra.errors import HydraException
    from omegaconf.errors import OmegaConfBaseException

    with pytest.raises((HydraException, OmegaConfBaseException)) as info:
        cfg = compose(override)
        from omegaconf import OmegaConf

        OmegaConf.to_container(cfg, resolve=True)
    assert message in error_text(info.value)


def test_default_config_composes_and_passes_the_checks():
    cfg = compose()
    check(cfg)
    assert (cfg.env.name, cfg.algo.algo, cfg.distill, cfg.baseline) == ("officeworld", "dqn", True, "automaton")
    # the ${fraction:...} interpolations resolve to frame counts within the budget
    assert cfg.algo.total_frames == cfg.env.frames.dqn
    assert 0 < cfg.algo.eps_frames < cfg.algo.total_frames and 0 < cfg.algo.eval_every < cfg.algo.total_frames
    assert cfg.teacher.total_frames == cfg.env.teacher_frames == cfg.teacher.buffer_size
    assert cfg.teacher.lr == cfg.env.teacher_lr == 0.5
    # the coarsened student data makes a stochastic surrogate: a smaller teacher α
    assert compose("env=dungeon_quest").teacher.lr == 0.1


def test_an_env_algo_pair_specializes_only_itself_and_the_command_line_still_wins():
    cfg = compose("env=blind_craftsman", "algo=dqn")
    check(cfg)
    assert (cfg.algo.gamma, cfg.teacher.gamma, cfg.reward.step_cost) == (0.95, 0.95, 0.05)
    for other in (("env=blind_craftsman", "algo=qlearning"), ("env=officeworld", "algo=dqn")):
        cfg = compose(*other)
        assert (cfg.algo.gamma, cfg.reward.step_cost) == (0.99, 0.01), other
    cfg = compose("env=blind_craftsman", "algo=dqn", "algo.gamma=0.9", "reward.step_cost=0.1")
    assert (cfg.algo.gamma, cfg.teacher.gamma, cfg.reward.step_cost) == (0.9, 0.9, 0.1)


@pytest.mark.parametrize("overrides, message", [
    (("baseline=qas",), "distill=false"),
    (("baseline=crw", "distill=false"), "baseline must be one of"),
    (("stop_after=student",), "stop_after"),
    (("distill=false", "algo.lr=-1"), "algo.lr must be > 0"),
    (("baseline=qas", "distill=false", "dfa_source=ground_truth"), "dfa_source"),
    (("env=dungeon_quest", "algo=td3", "env.surrogate_source=teacher_env"), "student_abstracted"),
])
def test_inconsistent_options_are_refused(overrides, message):
    cfg = compose(*overrides)
    with pytest.raises(ValueError, match=message):
        check(cfg)


def test_another_algorithms_field_is_refused_when_the_config_is_composed():
    from hydra.errors import ConfigCompositionException

    with pytest.raises(ConfigCompositionException) as err:
        compose("distill=false", "algo=td3", "algo.double_dqn=true")  # a DQN field: not in TD3Config
    assert "double_dqn" in error_text(err.value) and "TD3Config" in error_text(err.value)


def test_resume_after_sigkill_counts_every_frame_once(tmp_path):
    # Tabular online Q-learning makes one gradient step per frame: a lost or repeated frame shows
    # as grad_steps != frames.
    overrides = ("env=dungeon_quest", "algo=qlearning", "algo.batch_size=1", "distill=false", "dfa_source=ground_truth",
                 "env.frames.qlearning=16000", "checkpoint_every=2048", "progress=false",
                 f"hydra.run.dir={tmp_path}")
    checkpoint = tmp_path / "student_checkpoint.pt"
    # The run waits after its first checkpoint while the hold file exists: killed mid-student by
    # construction, however fast the student is.
    hold = tmp_path.parent / f"{tmp_path.name}.hold"
    hold.touch()
    process = subprocess.Popen([sys.executable, str(SCRIPT), *overrides], cwd=ROOT, stdout=subprocess.PIPE,
                               stderr=subprocess.STDOUT, text=True, start_new_session=True,
                               env={**os.environ, HOLD: str(hold)})
    try:
        output = []
        for line in process.stdout:
            output.append(line)
            if line.startswith(f"holding after {checkpoint}"):
                break
        assert process.poll() is None, f"the run ended without holding:\n{''.join(output)[-2000:]}"
        os.killpg(process.pid, signal.SIGKILL)
    finally:
        process.wait()
        hold.unlink()
    killed_at = load_checkpoint(checkpoint)["counters"]
    assert killed_at["frames"] == 2048  # the first checkpoint
    assert not (tmp_path / "summary.json").exists()

    run(*overrides, "resume=true")
    rows = read_csv(tmp_path / "student_metrics.csv")
    frames = [row["frames"] for row in rows]
    assert frames == sorted(set(frames))  # no evaluation repeated
    assert frames[-1] == 16_000 and all(row["grad_steps"] == row["frames"] for row in rows)
    assert [r for r in rows if r["frames"] <= killed_at["frames"]] == killed_at["metrics"]
    final = load_checkpoint(checkpoint)["counters"]
    assert final["frames"] == final["grad_steps"] == 16_000
    assert json.loads((tmp_path / "summary.json").read_text())["student"]["frames"] == 16_000


# basic in the default run; the two launchers of the results sweep and SLURM's local stand-in
# take ~30 s each (pytest -m slow)
@pytest.mark.parametrize("launcher", ["basic", pytest.param("joblib", marks=pytest.mark.slow),
                                      pytest.param("submitit_local", marks=pytest.mark.slow)])
def test_multirun_sweeps(launcher, tmp_path):
    extra = [] if launcher == "basic" else [f"hydra/launcher={launcher}"]
    if launcher == "joblib":
        extra.append("hydra.launcher.n_jobs=2")
    if launcher == "submitit_local":
        extra += ["hydra.launcher.timeout_min=5", "hydra.launcher.cpus_per_task=1"]
    run("--multirun", *TINY, "distill=false", "dfa_source=ground_truth", "seed=0,1", *extra,
        f"hydra.sweep.dir={tmp_path}")
    runs = sorted(p.parent for p in tmp_path.rglob("summary.json"))
    assert [json.loads((p / "summary.json").read_text())["config"]["seed"] for p in runs] == [0, 1]
    if launcher == "basic":  # the sweep's report: one row over both seeds
        table = subprocess.run([sys.executable, str(ROOT / "experiments" / "report.py"), str(tmp_path)], cwd=ROOT,
                               capture_output=True, text=True, check=True).stdout
        assert "| dungeon_quest | qlearning | no_distill (true DFA) | 2 |" in table


@pytest.mark.slow  # seven runs and a relaunch: ~3 minutes
def test_results_sweep_part_then_report_then_resume(tmp_path):
    # experiments/sweep.sh: one part (7 methods, one seed, tiny budgets), the report, and a
    # second launch that finds every run done.
    env = {**os.environ, "SWEEPS": str(tmp_path / "sweeps"), "DOCS": str(tmp_path / "docs"), "TEN": "0",
           "JOBS": "2", "EXTRA": " ".join(o for o in TINY if o != "progress=false")}
    script = str(ROOT / "experiments" / "sweep.sh")
    first = subprocess.run(["bash", script, "dq_qlearning", "report"], env=env, capture_output=True, text=True,
                           timeout=600)
    assert first.returncode == 0, first.stderr[-3000:]
    with open(tmp_path / "docs" / "results" / "runs.csv", newline="") as f:
        methods = sorted(row["method"] for row in csv.DictReader(f))
    assert methods == ["crm", "distill (planned teacher)", "distill (planned teacher, env reward)",
                       "lifted (planned teacher)", "lifted (true DFA, planned teacher)", "no_distill", "qas"]
    assert (tmp_path / "docs" / "img" / "results" / "dungeon_quest_qlearning.png").is_file()
    summaries = sorted((tmp_path / "sweeps").rglob("summary.json"))
    before = [p.stat().st_mtime_ns for p in summaries]
    again = subprocess.run(["bash", script, "dq_qlearning"], env=env, capture_output=True, text=True, timeout=600)
    assert again.returncode == 0, again.stderr[-3000:]
    assert [p.stat().st_mtime_ns for p in summaries] == before  # nothing re-ran
    bad = subprocess.run(["bash", script, "nowhere"], env=env, capture_output=True, text=True, timeout=60)
    assert bad.returncode == 2 and "unknown part 'nowhere'" in bad.stderr


def test_logger_choice(tmp_path):
    logger = make_logger("csv", tmp_path, "student")
    logger.log_scalar("success_rate", 0.5, step=64)
    assert "0.5" in (tmp_path / "logs" / "student" / "scalars" / "success_rate.csv").read_text()
    assert make_logger("none", tmp_path, "student") is None
    try:
        import tensorboard  # noqa: F401
    except ImportError:
        with pytest.raises(ValueError, match=r"tensorboard.*\[tensorboard\]"):
            make_logger("tensorboard", tmp_path, "student")
    else:
        make_logger("tensorboard", tmp_path, "teacher").log_scalar("loss", 1.0, step=1)
        assert list((tmp_path / "logs" / "teacher").rglob("events.out.tfevents*"))
