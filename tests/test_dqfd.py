"""DQfD as the offline-to-online baseline (Hester et al. 2018): the large-margin loss
(objectives.LargeMarginDQNLoss), its demonstrations (offline_transitions(episodes="successful")),
the flag the loop puts on offline rows, the pre-training phase (algo.pretrain_updates) and the
pipeline's run of it."""

from __future__ import annotations

import dataclasses

import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st
from tensordict import TensorDict
from tensordict.nn import TensorDictModule, TensorDictSequential
from torchrl.data import OneHot
from torchrl.modules import QValueModule
from train_helpers import compose

from torchrl_automaton.automata import EpisodeEnd
from torchrl_automaton.data import collect_dataset
from torchrl_automaton.envs import make_env
from torchrl_automaton.objectives import DistillationDQNLoss, LargeMarginDQNLoss
from torchrl_automaton.pipeline import run
from torchrl_automaton.trainers import DQNConfig, build_agent, make_agent_env, offline_transitions, train
from torchrl_automaton.trainers.config import TrainConfig


class _Constant(torch.nn.Module):
    """Q(s, ·) = the given values, whatever the observation (its only parameter is them)."""

    def __init__(self, values) -> None:
        super().__init__()
        self.values = torch.nn.Parameter(torch.tensor(values))

    def forward(self, observation):
        return self.values.expand(*observation.shape[:-1], -1)


def _loss(values, **kwargs) -> LargeMarginDQNLoss:
    spec = OneHot(len(values))
    net = TensorDictModule(_Constant(values), ["observation"], ["action_value"])
    return LargeMarginDQNLoss(TensorDictSequential(net, QValueModule(spec=spec)), action_space=spec,
                              delay_value=False, **kwargs)


def _batch(actions, demonstration, n: int = 3) -> TensorDict:
    rows = len(actions)
    return TensorDict({
        "observation": torch.zeros(rows, 2), "action": torch.eye(n)[actions],
        "offline": torch.tensor(demonstration),
        "next": {"observation": torch.zeros(rows, 2), "reward": torch.zeros(rows, 1),
                 "done": torch.ones(rows, 1, dtype=torch.bool), "terminated": torch.ones(rows, 1, dtype=torch.bool)},
    }, [rows])


def test_the_margin_term_is_hester_et_als_on_the_demonstration_rows_only():
    """Q = (1.0, 0.5, 0.9), a_E = 1, l = 0.8: max(1.8, 0.5, 1.7) − 0.5 = 1.3 (× λ); the
    non-demonstration rows, whose action 0 would give 0.8, do not count."""
    out = _loss([1.0, 0.5, 0.9], margin=0.8, margin_weight=2.0)(_batch([1, 1, 0, 0], [True, True, False, False]))
    assert out["loss_margin"].item() == pytest.approx(2.0 * 1.3)
    # a demonstrated action greedy by the margin costs nothing
    out = _loss([2.0, 0.5, 0.9], margin=0.8)(_batch([0, 0], [True, True]))
    assert out["loss_margin"].item() == pytest.approx(0.0)
    # no demonstration in the batch: zero, and the TD loss is DQNLoss's own
    out = _loss([1.0, 0.5, 0.9])(_batch([1], [False]))
    assert out["loss_margin"].item() == 0.0 and out["loss"].item() == pytest.approx(0.5 ** 2)


@settings(max_examples=6, deadline=None)
@given(values=st.lists(st.floats(-3, 3), min_size=2, max_size=6), data=st.data())
def test_descending_the_margin_term_makes_the_demonstrated_action_greedy(values, data):
    """The term's gradient lowers the other actions and raises a_E until a_E leads by ~l."""
    expert = data.draw(st.integers(0, len(values) - 1))
    loss = _loss(values, margin=0.5)
    optim = torch.optim.SGD(loss.parameters(), lr=0.1)
    batch = _batch([expert] * 4, [True] * 4, n=len(values))
    for _ in range(200):
        optim.zero_grad()
        loss(batch)["loss_margin"].backward()
        optim.step()
    q = loss.value_network_params["module", "0", "module", "values"].detach()
    assert int(q.argmax()) == expert
    assert loss(batch)["loss_margin"].item() < 0.06


def test_the_margin_term_refuses_what_it_cannot_read():
    with pytest.raises(ValueError, match="margin must be finite and > 0"):
        _loss([1.0, 0.0], margin=0.0)
    with pytest.raises(ValueError, match="margin_weight"):
        _loss([1.0, 0.0], margin_weight=-1.0)
    with pytest.raises(TypeError, match="margin must be a real number"):
        _loss([1.0, 0.0], margin=True)
    batch = _batch([0], [True], n=2)
    with pytest.raises(KeyError, match="demonstration flag 'offline'"):
        _loss([1.0, 0.0])(batch.exclude("offline"))
    batch.set("offline", torch.ones(1))
    with pytest.raises(TypeError, match="must be bool"):
        _loss([1.0, 0.0])(batch)
    # set_keys names another flag
    loss = _loss([1.0, 0.0])
    loss.set_keys(demonstration="expert")
    assert loss(_batch([1], [True], n=2).rename_key_("offline", "expert"))["loss_margin"].item() == pytest.approx(1.8)


@pytest.fixture(scope="module")
def officeworld_data():
    data = collect_dataset("officeworld", "student", num_episodes=200, batch_size=200, seed=0)
    assert int((data.episodes["end"] == int(EpisodeEnd.SUCCESS)).sum()) >= 2  # the tests need demonstrations
    return data


def _agent_env(rows: int = 1):
    base = make_env("officeworld", batch_size=[rows])
    return make_agent_env(base, DQNConfig(), base.task_dfa())


def test_demonstrations_are_the_successful_episodes_steps(officeworld_data):
    data = officeworld_data
    success = data.episodes["end"] == int(EpisodeEnd.SUCCESS)
    demos = offline_transitions(data, _agent_env(), episodes="successful")
    assert demos.shape[0] == int(data.episodes["length"][success].sum())
    assert int(demos["next", "done"].sum()) == int(success.sum()) == int(demos["next", "terminated"].sum())
    assert not demos["next", "truncated"].any()
    # each demonstration ends where the task is done: the product reward's success
    assert (demos["next", "env_reward"][demos["next", "done"]] > 0).all()
    with pytest.raises(ValueError, match="'all' or 'successful'"):
        offline_transitions(data, _agent_env(), episodes="best")
    none = collect_dataset("officeworld", "student", num_episodes=2, batch_size=2, seed=0)
    assert not (none.episodes["end"] == int(EpisodeEnd.SUCCESS)).any()
    with pytest.raises(ValueError, match="none of the dataset's"):
        offline_transitions(none, _agent_env(), episodes="successful")


def test_dqfd_settings_without_offline_data_are_refused():
    with pytest.raises(ValueError, match="demo_margin=0.8 is DQfD's margin"):
        DQNConfig(demo_margin=0.8).validate()
    with pytest.raises(ValueError, match="pretrain_updates=10 is about the offline data"):
        DQNConfig(pretrain_updates=10).validate()
    with pytest.raises(ValueError, match="offline_episodes='successful' is about the offline data"):
        DQNConfig(offline_episodes="successful").validate()
    with pytest.raises(ValueError, match="'all' or 'successful'"):
        DQNConfig(offline_ratio=0.5, offline_episodes="good").validate()
    with pytest.raises(ValueError, match="demo_weight must be >= 0"):
        DQNConfig(offline_ratio=0.5, demo_margin=0.8, demo_weight=-1.0).validate()
    assert TrainConfig.__dataclass_fields__["pretrain_updates"].default == 0


def test_a_dqn_with_a_margin_builds_the_large_margin_loss_and_steps_on_both_terms():
    env = _agent_env(2)
    cfg = DQNConfig(offline_ratio=0.5, demo_margin=0.8, demo_weight=0.5).validate()
    agent = build_agent(env, cfg)
    assert isinstance(agent.loss, LargeMarginDQNLoss) and agent.optimizers[0][1] == ("loss", "loss_margin")
    assert (agent.loss.margin, agent.loss.margin_weight) == (0.8, 0.5)
    with pytest.raises(ValueError, match="not combined with another loss class"):
        build_agent(env, cfg, loss_cls=DistillationDQNLoss)


def test_the_loop_flags_the_offline_rows_and_pretrains_on_them_first(officeworld_data):
    """pretrain_updates whole offline batches come before any collected frame (every row
    flagged), then each batch's offline share is flagged exactly (marked by an observation the
    env never emits)."""
    cfg = DQNConfig(total_frames=128, frames_per_batch=64, num_envs=16, batch_size=32, utd=2, offline_ratio=0.25,
                    pretrain_updates=5, init_random_frames=0, eval_episodes=2, eps_frames=100).validate()
    env = _agent_env(16)
    offline = offline_transitions(officeworld_data, env)
    offline.set("observation", torch.full_like(offline["observation"], 7.0))
    seen = []
    import torchrl_automaton.trainers.builders as builders

    original = builders.Agent.update

    def spy(self, batch, step=0):
        marked = (batch["observation"] == 7.0).all(-1)
        seen.append((step, int(marked.sum()), bool(torch.equal(batch["offline"], marked))))
        return original(self, batch, step)

    builders.Agent.update = spy
    try:
        result = train(env, cfg, eval_env=_agent_env(2), offline_data=offline)
    finally:
        builders.Agent.update = original
    assert seen[:5] == [(i, 32, True) for i in range(5)]
    assert seen[5:] and all(n == 8 and flagged for _, n, flagged in seen[5:])
    assert result.grad_steps == len(seen) == 5 + 2 * 2  # 2 collections × utd 2 after the pre-training
    # the first evaluation (frame 0) is the pre-trained agent's
    assert result.metrics[0]["frames"] == 0 and result.metrics[0]["grad_steps"] == 5


def test_pretraining_is_reproducible_and_does_what_it_says(officeworld_data):
    env_fn = lambda: _agent_env(16)  # noqa: E731
    cfg = DQNConfig(total_frames=64, frames_per_batch=64, num_envs=16, batch_size=32, offline_ratio=0.5,
                    demo_margin=0.8, offline_episodes="successful", pretrain_updates=20, init_random_frames=64,
                    eval_episodes=2).validate()
    demos = offline_transitions(officeworld_data, env_fn(), episodes="successful")
    one, two = (train(env_fn(), cfg, eval_env=_agent_env(2), offline_data=demos) for _ in range(2))
    for a, b in zip(one.agent.loss.parameters(), two.agent.loss.parameters()):
        assert torch.equal(a, b)
    untrained = train(env_fn(), dataclasses.replace(cfg, pretrain_updates=0), eval_env=_agent_env(2),
                      offline_data=demos)
    changed = [not torch.equal(a, b) for a, b in zip(one.agent.loss.parameters(), untrained.agent.loss.parameters())]
    assert any(changed)


SMALL_DQFD = ("env=officeworld", "algo=dqn", "distill=false", "dataset.episodes=200", "dataset.batch_size=200",
              "env.frames.dqn=1024", "algo.eval_every=512", "algo.init_random_frames=0", "algo.batch_size=32",
              "algo.offline_ratio=0.5", "algo.demo_margin=0.8", "algo.offline_episodes=successful",
              "algo.pretrain_updates=50", "progress=false", "logger=none", "env.eval_random_starts=0")


def test_the_pipeline_runs_dqfd_on_its_own_dataset(tmp_path):
    summary = run(compose(*SMALL_DQFD), tmp_path, env_group="officeworld")
    student = summary["student"]
    assert student["frames"] == 1024
    # 50 pre-training steps, then 4 per 64 frames: 1024 frames → 16 collections
    assert student["grad_steps"] == 50 + 16 * 4
    assert summary["config"]["algo"]["demo_margin"] == 0.8
