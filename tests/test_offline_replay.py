"""The offline dataset as replay (trainers.offline_replay, algo.offline_ratio: RLPD's symmetric
sampling), the random-start evaluation (env.eval_random_starts) and the stability figures."""

from __future__ import annotations

import dataclasses

import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st
from train_helpers import compose

from torchrl_automaton.data import collect_dataset
from torchrl_automaton.envs import make_env
from torchrl_automaton.pipeline import curve_figures, run
from torchrl_automaton.pipeline.config import check
from torchrl_automaton.trainers import DQNConfig, make_agent_env, offline_transitions, train
from torchrl_automaton.trainers.offline_replay import check_offline_transitions

# A DQN OfficeWorld run small enough for seconds.
SMALL_DQN = ("env=officeworld", "algo=dqn", "dataset.episodes=200", "dataset.batch_size=200",
             "env.teacher_frames=1024", "env.frames.dqn=1024", "algo.eval_every=512", "algo.init_random_frames=0",
             "algo.batch_size=32", "algo.prior_steps=1000", "progress=false", "logger=none")


@pytest.fixture(scope="module")
def officeworld_data():
    return collect_dataset("officeworld", "student", num_episodes=40, batch_size=40, seed=3)


def _agent_env(rows: int = 1, **kwargs):
    base = make_env("officeworld", batch_size=[rows], **kwargs)
    return make_agent_env(base, DQNConfig(), base.task_dfa())


@settings(max_examples=10, deadline=None)
@given(episode=st.integers(0, 39))
def test_offline_transitions_are_what_the_env_emits_for_the_same_actions(officeworld_data, episode):
    """Replaying an episode's actions in the agent env gives, step for step until the env ends the
    episode, the transition offline_transitions made of it: same observation, ω, reward, flags."""
    data = officeworld_data
    env = _agent_env()
    replay = offline_transitions(data, env)
    start, length = int(data.episodes["start"][episode]), int(data.episodes["length"][episode])
    actions = data.steps["action"][start:start + length]
    rollout = env.rollout(length, policy=_Scripted(actions), break_when_any_done=True)[0]
    stored = replay[start:start + rollout.shape[0]]
    for key in ("observation", "automaton_state", "action", ("next", "observation"), ("next", "automaton_state"),
                ("next", "reward"), ("next", "done"), ("next", "terminated")):
        assert torch.equal(rollout[key], stored[key]), key


class _Scripted:
    """A policy that plays the given actions in order."""

    def __init__(self, actions: torch.Tensor) -> None:
        self.actions, self.t = actions, 0

    def __call__(self, td):
        td.set("action", self.actions[self.t].view(1))
        self.t += 1
        return td


def test_offline_transitions_count_every_step_and_end_every_episode(officeworld_data):
    replay = offline_transitions(officeworld_data, _agent_env(4))
    assert replay.shape[0] == officeworld_data.num_steps
    assert int(replay["next", "done"].sum()) >= officeworld_data.num_episodes
    assert int(replay["next", "truncated"].sum()) == int((officeworld_data.episodes["end"] == 0).sum())


def test_offline_transitions_refuse_an_env_without_the_product_reward(officeworld_data):
    with pytest.raises(ValueError, match="no product reward"):
        offline_transitions(officeworld_data, make_env("officeworld"))
    with pytest.raises(TypeError, match="OfflineDataset"):
        offline_transitions({"steps": 1}, _agent_env())


def test_offline_data_must_match_what_the_env_collects(officeworld_data):
    env = _agent_env(4)
    replay = offline_transitions(officeworld_data, env)
    keys = check_offline_transitions(replay, env)
    assert "observation" in keys and ("next", "reward") in keys
    wrong = replay.clone()
    wrong.set("observation", wrong["observation"].double())
    with pytest.raises(ValueError, match="observation"):
        check_offline_transitions(wrong, env)
    with pytest.raises(ValueError, match="lacks"):
        check_offline_transitions(replay.exclude(("next", "terminated")), env)


def test_each_replay_batch_draws_its_offline_share(officeworld_data):
    """With offline_ratio r every update's batch holds round(r · batch_size) offline rows (marked
    here by an observation the env never emits) and the rest from the agent's own replay."""
    cfg = DQNConfig(total_frames=256, frames_per_batch=64, num_envs=16, batch_size=32, utd=2, offline_ratio=0.25,
                    init_random_frames=0, eval_episodes=2, eps_frames=100).validate()
    env = _agent_env(16)
    offline = offline_transitions(officeworld_data, env)
    offline.set("observation", torch.full_like(offline["observation"], 7.0))
    seen = []
    result = train(env, cfg, eval_env=_agent_env(2), offline_data=offline, evaluations=True)
    agent = result.agent
    original = agent.update

    def spy(batch, step=0):
        seen.append(int((batch["observation"] == 7.0).all(-1).sum()))
        assert batch.shape[0] == cfg.batch_size
        return original(batch, step)

    agent.update = spy
    train(env, dataclasses.replace(cfg, total_frames=128), eval_env=_agent_env(2), agent=agent,
          offline_data=offline)
    assert seen and all(n == 8 for n in seen)


def test_offline_data_is_given_exactly_with_a_ratio(officeworld_data):
    env = _agent_env(16)
    offline = offline_transitions(officeworld_data, env)
    plain = DQNConfig(total_frames=64, eval_episodes=2).validate()
    with pytest.raises(ValueError, match="exactly when"):
        train(env, plain, eval_env=_agent_env(2), offline_data=offline)
    with pytest.raises(ValueError, match="exactly when"):
        train(env, dataclasses.replace(plain, offline_ratio=0.5), eval_env=_agent_env(2))
    with pytest.raises(ValueError, match="needs replay"):
        DQNConfig(offline_ratio=0.5, replay=False).validate()
    with pytest.raises(ValueError, match="needs replay"):
        DQNConfig(offline_ratio=1.0).validate()
    with pytest.raises(ValueError, match="at least one"):
        train(env, dataclasses.replace(plain, offline_ratio=0.001), eval_env=_agent_env(2), offline_data=offline)


@pytest.mark.parametrize("overrides, match", [
    (["baseline=crm", "distill=false", "algo.offline_ratio=0.5"], "baseline=automaton only"),
    (["dfa_source=ground_truth", "distill=false", "algo.offline_ratio=0.5"], "collects none"),
    (["transfer=paper", "algo.offline_ratio=0.5"], "transfer other than paper"),
    (["algo.offline_ratio=0.5", "algo.replay=false"], "needs replay"),
    (["transfer_lr=0.0"], "transfer_lr"),
    (["env.eval_random_starts=-1"], "eval_random_starts"),
])
def test_the_pipeline_refuses_offline_replay_it_cannot_build(overrides, match):
    with pytest.raises(ValueError, match=match):
        check(compose("env=officeworld", *overrides), env_group="officeworld")


def test_a_user_env_without_random_starts_cannot_be_evaluated_from_them(tmp_path, monkeypatch):
    from torchrl_automaton.envs import register_env
    from torchrl_automaton.envs.officeworld import make as officeworld

    def fixed_start_env(role, batch_size=(1,), seed=None, time_limit=None):
        return officeworld(role, batch_size=batch_size, seed=seed, time_limit=time_limit)

    register_env("fixed_start_office", fixed_start_env)
    cfg = compose("env=officeworld", "env.name=fixed_start_office", "env.eval_random_starts=4", "algo=qlearning")
    with pytest.raises(ValueError, match="takes no random_start"):
        check(cfg, env_group="fixed_start_office")


def test_a_run_records_random_start_success_and_how_well_it_held(tmp_path):
    summary = run(compose(*SMALL_DQN, "algo.offline_ratio=0.5", "env.eval_random_starts=8"), tmp_path)
    student = summary["student"]
    assert 0.0 <= student["random_start_success_rate"] <= 1.0
    assert student["share_at_90_after_first"] is not None
    header = (tmp_path / "student_metrics.csv").read_text().splitlines()[0]
    assert "random_start_success_rate" in header
    again = run(compose(*SMALL_DQN, "algo.offline_ratio=0.5", "env.eval_random_starts=8"), tmp_path / "again")
    assert again["student"] == student  # same config and seed: the same numbers


def test_training_evaluates_from_random_starts_too():
    """train(random_start_env=...) adds each evaluation's success from rows that start on many
    cells (the map-start rows all start on one)."""
    anywhere = _agent_env(16, seed=5, random_start=True)
    assert len(anywhere.reset()["position"].unique()) > 4
    assert len(_agent_env(16, seed=5).reset()["position"].unique()) == 1
    cfg = DQNConfig(total_frames=128, frames_per_batch=64, num_envs=16, eval_every=64, eval_episodes=4).validate()
    result = train(_agent_env(16), cfg, eval_env=_agent_env(4), random_start_env=anywhere)
    assert [set(m) >= {"success_rate", "random_start_success_rate"} for m in result.metrics] == [True] * 3
    with pytest.raises(ValueError, match="random_start_env"):
        train(_agent_env(16), cfg, eval_env=_agent_env(4), random_start_env=make_env("officeworld", batch_size=[]))


def test_stability_figures_read_every_evaluation_after_the_first():
    rows = [{"frames": 0, "success_rate": 1.0}, {"frames": 10, "success_rate": 1.0},
            {"frames": 20, "success_rate": 0.0}, {"frames": 30, "success_rate": 0.9375}]
    figures = curve_figures(rows)
    assert figures["share_at_90_after_first"] == pytest.approx(2 / 3)
    assert figures["min_success_after_first"] == 0.0
    assert curve_figures(rows[:1])["share_at_90_after_first"] is None
    assert curve_figures([rows[0], rows[1]])["min_success_after_first"] == 1.0


def test_offline_data_must_hold_what_the_agent_reads(officeworld_data):
    env = _agent_env(16)
    offline = offline_transitions(officeworld_data, env).exclude(("next", "automaton_onehot"))
    cfg = DQNConfig(total_frames=64, eval_episodes=2, offline_ratio=0.5).validate()
    with pytest.raises(ValueError, match="which the agent reads"):
        train(env, cfg, eval_env=_agent_env(2), offline_data=offline)


def test_continuous_offline_transitions_fit_a_td3_students_env():
    """RLPD for TD3 (algo.offline_ratio with algo=td3): the plane's float actions and positions."""
    from torchrl_automaton.trainers import TD3Config

    data = collect_dataset("dungeon_quest_continuous", "student", num_episodes=6, batch_size=6, seed=1)
    base = make_env("dungeon_quest_continuous", batch_size=[4])
    env = make_agent_env(base, TD3Config(), base.task_dfa())
    replay = offline_transitions(data, env)
    assert replay["action"].dtype == torch.float32 and replay["action"].shape == (data.num_steps, 2)
    assert torch.equal(replay["action"], data.steps["action"].float())
    assert "observation" in check_offline_transitions(replay, env)
