"""Fast tests of the training loop, builders and baselines (tiny budgets; learning checks are slow)."""

from __future__ import annotations

import dataclasses
import hashlib

import pytest
import torch
from tensordict import TensorDict
from torchrl.objectives import DQNLoss
from torchrl.record.loggers import CSVLogger

from torchrl_automaton.envs import make_env
from torchrl_automaton.trainers import (
    EVAL_METRICS,
    DDPGConfig,
    DQNConfig,
    QLearningConfig,
    TabularQ,
    TD3Config,
    TrainConfig,
    algorithm,
    build_agent,
    counterfactual_transitions,
    evaluate,
    find_automaton_transform,
    find_product_reward,
    make_agent_env,
    train,
)
from torchrl_automaton.trainers.baselines import reward_transforms_after

torch.set_num_threads(1)

TINY = {"total_frames": 64, "frames_per_batch": 16, "num_envs": 4, "batch_size": 8, "eval_episodes": 2,
        "eval_every": 32}


def env_factory(name: str, cfg: TrainConfig, role: str = "teacher", **transform_kwargs):
    def env_fn(batch_size: int, seed: int):
        base = make_env(name, role=role, batch_size=[batch_size], seed=seed)
        dfa = base.task_dfa() if cfg.baseline in ("distill", "no_distill", "crm") else None
        return make_agent_env(base, cfg, dfa, **transform_kwargs)

    return env_fn


# ---------------------------------------------------------------- end to end, every algo
@pytest.mark.parametrize("algo, env_name, extra", [
    ("qlearning", "dungeon_quest", {"target_update": "none", "replay": False, "batch_size": 1, "lr": 0.5}),
    ("qlearning", "dungeon_quest", {"target_update": "hard", "hard_update_period": 4}),
    ("dqn", "dungeon_quest", {"double_dqn": True}),
    ("dqn", "officeworld", {"target_update": "soft"}),
    ("ddpg", "dungeon_quest_continuous", {"target_update": "soft"}),
    ("td3", "dungeon_quest_continuous", {"target_update": "soft", "init_random_frames": 16}),
])
def test_loop_runs_end_to_end(algo, env_name, extra):
    cfg = algorithm(algo).config(**{**TINY, **extra})
    role = "student" if env_name == "dungeon_quest_continuous" else "teacher"
    result = train(env_factory(env_name, cfg, role), cfg)
    assert result.frames == 64
    assert [m["frames"] for m in result.metrics] == [0, 32, 64]
    assert result.grad_steps > 0
    for m in result.metrics:
        assert set(EVAL_METRICS) <= set(m)
        assert 0.0 <= m["success_rate"] <= 1.0


@pytest.mark.parametrize("baseline", ["no_automaton", "qas", "crm"])
@pytest.mark.parametrize("algo", ["qlearning", "dqn"])
def test_baselines_run(baseline, algo):
    cfg = algorithm(algo).config(baseline=baseline, **TINY,
                      **({"target_update": "none"} if algo == "qlearning" else {}))
    result = train(env_factory("dungeon_quest", cfg), cfg)
    assert result.frames == 64
    if baseline == "crm":  # 8 automaton states: 8 stored transitions per real frame
        assert len(result.replay_buffer) == 64 * 8


def test_td3_crm_continuous():
    cfg = TD3Config(baseline="crm", target_update="soft", **TINY)
    assert train(env_factory("dungeon_quest_continuous", cfg, "student"), cfg).frames == 64


@pytest.mark.parametrize("noise", ["gaussian", "ou"])
def test_continuous_exploration_noise(noise):
    # The noise is the collected action minus the greedy one (the policy barely moves at lr 1e-12):
    # OU is temporally correlated, Gaussian is not.
    cfg = TD3Config(target_update="soft", noise=noise, ou_theta=3.0, noise_sigma_init=0.5,
                      noise_sigma_end=0.5, lr=1e-12, total_frames=512, frames_per_batch=64, num_envs=1,
                      batch_size=8, eval_episodes=1, seed=3)
    result = train(env_factory("dungeon_quest_continuous", cfg, "student"), cfg)
    data = result.replay_buffer[:]
    with torch.no_grad():
        eps = (data["action"] - result.agent.policy(data.clone())["action"])[:, 0]
    lag1 = torch.corrcoef(torch.stack([eps[:-1], eps[1:]]))[0, 1]
    assert (lag1 > 0.8) if noise == "ou" else (abs(lag1) < 0.2), float(lag1)
    if noise == "ou":
        assert "is_init" in data.keys()  # the loop added the InitTracker OU resets on


def test_actor_penalty_adds_the_squared_pre_activation_when_the_actor_updates():
    base = make_env("dungeon_quest_continuous", batch_size=[8], seed=0)
    env = make_agent_env(base, TD3Config(target_update="soft"), base.task_dfa())
    batch = env.rollout(4, break_when_any_done=False).reshape(-1)
    for penalty, margin in ((0.0, 0.0), (0.5, 0.0), (0.5, 0.05)):
        torch.manual_seed(0)
        agent = build_agent(env, TD3Config(target_update="soft", actor_penalty=penalty, policy_delay=2,
                                           actor_penalty_margin=margin))
        torch.manual_seed(1)  # TD3's target smoothing noise: the same draw in both calls
        out = agent.loss(batch.clone())
        with agent.loss.actor_network_params.to_module(agent.loss.actor_network), torch.no_grad():
            pre = agent.loss.actor_network(batch.select(*agent.in_keys).clone())["param"]
        if margin:  # only the part of |u| beyond the margin is penalized, and some of it is inside
            assert 0 < int((pre.abs() < margin).sum()) < pre.numel()
        beyond = (pre.abs() - margin).clamp_min(0.0)
        expected = float(out["loss_qvalue"] + out["loss_actor"]) + penalty * float(beyond.pow(2).mean())
        torch.manual_seed(1)
        assert agent.update(batch.clone(), step=0) == pytest.approx(expected, rel=1e-6)  # the actor is due
        torch.manual_seed(2)
        critic_only = float(agent.loss(batch.clone())["loss_qvalue"])
        torch.manual_seed(2)
        assert agent.update(batch.clone(), step=1) == pytest.approx(critic_only, rel=1e-6)  # no penalty
    with pytest.raises(TypeError, match="actor_penalty"):
        DQNConfig(actor_penalty=0.1)  # an actor-critic field
    for bad in (-0.1, float("inf"), float("nan")):
        with pytest.raises(ValueError, match="actor_penalty_margin"):
            TD3Config(target_update="soft", actor_penalty_margin=bad).validate()
    for bad in ("greedy", "", None):
        with pytest.raises(ValueError, match="TD3Config.actor_start must be 'ascent' or 'clone'"):
            TD3Config(target_update="soft", actor_start=bad).validate()
    assert DDPGConfig(target_update="soft", actor_start="clone").validate().actor_start == "clone"


def test_the_actor_anchor_holds_the_actor_near_its_first_update_fades_and_is_checkpointed(tmp_path):
    from torchrl_automaton.trainers.checkpoint import load_checkpoint, restore_checkpoint, save_checkpoint

    base = make_env("dungeon_quest_continuous", batch_size=[8], seed=0)
    fields = {"target_update": "soft", "policy_delay": 1, "lr": 1e-2, "frames_per_batch": 64, "utd": 1}
    env = make_agent_env(base, TD3Config(**fields), base.task_dfa())
    batch = env.rollout(4, break_when_any_done=False).reshape(-1)

    def acted(agent, params=None):
        params = agent.loss.actor_network_params if params is None else params
        with params.to_module(agent.loss.actor_network), torch.no_grad():
            return agent.loss.actor_network(batch.select(*agent.in_keys).clone())["action"]

    drift = {}
    for weight in (0.0, 100.0):  # the critic's gradient moves an unanchored actor; the anchor keeps it
        torch.manual_seed(0)
        agent = build_agent(env, TD3Config(**fields, actor_anchor=weight))
        start = acted(agent)
        for step in range(40):
            agent.update(batch.clone(), step=step)
        drift[weight] = float((acted(agent) - start).norm(dim=-1).mean())
    assert drift[100.0] < 0.2 * drift[0.0], drift

    # 640 frames at utd 1 and 64 frames per batch: the weight 2 falls to 0 over 10 gradient steps
    torch.manual_seed(0)
    agent = build_agent(env, TD3Config(**fields, actor_anchor=2.0, actor_anchor_frames=640))
    for step in range(11):
        torch.manual_seed(step)
        out = agent.loss(batch.clone())
        plain = float(out["loss_qvalue"] + out["loss_actor"])
        distance = 0.0 if step == 0 else float((acted(agent) - acted(agent, agent.anchor_params)).pow(2).sum(-1).mean())
        if step == 5:
            assert distance > 0
        torch.manual_seed(step)
        total = agent.update(batch.clone(), step=step)
        assert total == pytest.approx(plain + 2.0 * max(0.0, 1 - step / 10) * distance, rel=1e-5), step

    cfg = TD3Config(**fields, actor_anchor=2.0, actor_anchor_frames=640)
    save_checkpoint(tmp_path / "c.pt", cfg, agent, None, {"frames": 0})
    fresh = build_agent(env, cfg)
    restore_checkpoint(load_checkpoint(tmp_path / "c.pt"), cfg, fresh, None)
    assert torch.equal(acted(fresh, fresh.anchor_params), acted(agent, agent.anchor_params))
    for bad in (-1.0, float("nan")):
        with pytest.raises(ValueError, match="actor_anchor"):
            TD3Config(target_update="soft", actor_anchor=bad).validate()
    with pytest.raises(ValueError, match="actor_anchor_frames must be >= 0"):
        DDPGConfig(target_update="soft", actor_anchor_frames=-1).validate()


# ---------------------------------------------------------------- determinism
def test_same_seed_same_metrics():
    cfg = DQNConfig(seed=3, eps_frames=64, **{**TINY, "total_frames": 96})
    a = train(env_factory("dungeon_quest", cfg), cfg)
    b = train(env_factory("dungeon_quest", cfg), cfg)
    assert a.metrics == b.metrics
    for pa, pb in zip(a.agent.policy.parameters(), b.agent.policy.parameters()):
        assert torch.equal(pa, pb)
    other = DQNConfig(seed=4, eps_frames=64, **{**TINY, "total_frames": 96})
    c = train(env_factory("dungeon_quest", other), other)
    assert any(not torch.equal(pa, pc) for pa, pc in zip(a.agent.policy.parameters(), c.agent.policy.parameters()))


def test_same_seed_same_metrics_td3():
    cfg = TD3Config(target_update="soft", seed=1, **TINY)
    a = train(env_factory("dungeon_quest_continuous", cfg, "student"), cfg)
    b = train(env_factory("dungeon_quest_continuous", cfg, "student"), cfg)
    assert a.metrics == b.metrics


# ---------------------------------------------------------------- tabular: TD targets of the DQNLoss, table writes
def _transition(position, omega, action, reward, next_position, next_omega, terminated):
    B = len(position)
    term = torch.tensor(terminated).reshape(B, 1)
    return TensorDict({
        "position": torch.tensor(position), "automaton_state": torch.tensor(omega), "action": torch.tensor(action),
        "next": {"position": torch.tensor(next_position), "automaton_state": torch.tensor(next_omega),
                 "reward": torch.tensor(reward).reshape(B, 1), "terminated": term, "done": term.clone(),
                 "truncated": torch.zeros(B, 1, dtype=torch.bool)},
    }, [B])


@pytest.mark.parametrize("terminated", [False, True])
def test_tabular_step_equals_q_learning_update(terminated):
    alpha, gamma = 0.3, 0.9
    cfg = QLearningConfig(target_update="none", replay=False, batch_size=1, lr=alpha, gamma=gamma)
    base = make_env("dungeon_quest", role="teacher", batch_size=[1])
    agent = build_agent(make_agent_env(base, cfg, base.task_dfa()), cfg)
    table: TabularQ = agent.policy[0].module
    with torch.no_grad():
        table.table.copy_(torch.randn_like(table.table, generator=torch.Generator().manual_seed(0)))
    Q = table.table.detach().clone()
    s, w, a, r, s2, w2 = 7, 1, 2, 0.25, 8, 4
    expected = Q.clone()
    target = r + (0.0 if terminated else gamma * Q[s2, w2].max())
    expected[s, w, a] = Q[s, w, a] + alpha * (target - Q[s, w, a])

    assert agent.optimizers == []  # no gradient step: the table is written directly
    agent.update(_transition([s], [w], [a], [r], [s2], [w2], [terminated]))
    torch.testing.assert_close(table.table.detach(), expected, rtol=0, atol=1e-6)


def test_tabular_batch_gives_every_distinct_entry_its_own_update():
    # Distinct (s, ω, a) rows of one batch: each gets its own full α-update.
    alpha, gamma = 0.5, 0.95
    cfg = QLearningConfig(target_update="none", lr=alpha, gamma=gamma)
    base = make_env("dungeon_quest", role="teacher", batch_size=[1])
    agent = build_agent(make_agent_env(base, cfg, base.task_dfa()), cfg)
    table = agent.policy[0].module.table
    with torch.no_grad():
        table.uniform_(-1, 1, generator=torch.Generator().manual_seed(1))
    Q = table.detach().clone()
    batch = _transition([0, 3], [0, 2], [3, 1], [0.0, 1.0], [1, 8], [0, 7], [False, True])
    expected = Q.clone()
    expected[0, 0, 3] += alpha * (gamma * Q[1, 0].max() - Q[0, 0, 3])
    expected[3, 2, 1] += alpha * (1.0 - Q[3, 2, 1])
    agent.update(batch)
    torch.testing.assert_close(table.detach(), expected, rtol=0, atol=1e-6)


def test_make_agent_env_passes_transform_options_over_its_defaults():
    base = make_env("dungeon_quest", role="teacher", batch_size=[2])
    cfg = DQNConfig(baseline="no_distill", gamma=0.9)
    env = make_agent_env(base, cfg, base.task_dfa())
    default, reward = find_automaton_transform(env), find_product_reward(env)
    assert (default.onehot, default.terminate) == (True, True)
    assert (reward.gamma, reward.step_cost, reward.shaping, reward.shaping_scale) == (0.9, 0.0, True, 1.0)
    env = make_agent_env(base, cfg, base.task_dfa(), gamma=0.5, step_cost=0.1, shaping=False, shaping_scale=0.5,
                         onehot=False)
    tuned, reward = find_automaton_transform(env), find_product_reward(env)
    assert (tuned.onehot, reward.gamma, reward.step_cost, reward.shaping, reward.shaping_scale) == (
        False, 0.5, 0.1, False, 0.5)
    # the env's own reward with ω in the state: no ProductReward, and no reward options to ignore
    own = make_agent_env(base, cfg, base.task_dfa(), product_reward=False)
    assert find_product_reward(own) is None and find_automaton_transform(own).onehot
    assert "env_reward" not in own.observation_spec.keys()
    with pytest.raises(ValueError, match="step_cost"):
        make_agent_env(base, cfg, base.task_dfa(), product_reward=False, step_cost=0.1)
    with pytest.raises(ValueError, match="ignore"):
        make_agent_env(base, DQNConfig(baseline="no_automaton"), step_cost=0.1)


# ---------------------------------------------------------------- CRM
def test_counterfactual_transitions_one_per_automaton_state():
    base = make_env("dungeon_quest", role="teacher", batch_size=[4], seed=0)
    env = make_agent_env(base, DQNConfig(baseline="crm"), base.task_dfa())
    transform, reward = find_automaton_transform(env), find_product_reward(env)
    torch.manual_seed(0)
    real = env.rollout(60, break_when_any_done=False).reshape(-1)
    B, Q = real.shape[0], transform.num_states
    assert reward_transforms_after(env, transform) == [reward]
    cf = counterfactual_transitions(real, transform, [reward])
    assert cf.shape == (Q * B,)
    dfa = base.task_dfa()
    sigma = real["next", "label"]
    for q in range(Q):
        rows = cf[q * B:(q + 1) * B]
        assert (rows["automaton_state"] == q).all()
        torch.testing.assert_close(rows["next", "automaton_state"], dfa.delta[q, sigma])
        torch.testing.assert_close(rows["automaton_onehot"], torch.eye(Q)[[q] * B])
        torch.testing.assert_close(rows["next", "automaton_onehot"], torch.eye(Q)[dfa.delta[q, sigma]])
        assert torch.equal(rows["next", "reward"].squeeze(-1), reward.symbol_table()[q, sigma])
        # the env part is unchanged
        assert torch.equal(rows["next", "position"], real["next", "position"])
        assert torch.equal(rows["action"], real["action"])
    # the real transitions are among them, unchanged
    index = real["automaton_state"] * B + torch.arange(B)
    for key in (("next", "reward"), ("next", "env_reward"), ("next", "automaton_state"), ("next", "terminated"),
                ("next", "done")):
        assert torch.equal(cf[index][key], real[key])
    assert torch.equal(cf["next", "env_reward"], real["next", "env_reward"].repeat(Q, 1))  # the env's, kept
    # without a product reward (the env's own), every row keeps the real reward
    kept = counterfactual_transitions(real, transform)
    assert torch.equal(kept["next", "reward"], real["next", "reward"].repeat(Q, 1))


def test_counterfactual_termination_is_each_automaton_states_own():
    # a then b accepts, c kills. Real steps: (A) ω=1 --b--> accept, ended by the automaton; (B) ω=0
    # --none--> 0, ended by the env; (C) ω=0 --a--> 1, truncated; (D) ω=0 --c--> dead.
    from torchrl_automaton.automata import DFA
    from torchrl_automaton.transforms import AutomatonTransform

    dfa = DFA.from_transitions(4, ("none", "a", "b", "c"), {(0, 1): 1, (1, 2): 2, (0, 3): 3, (1, 3): 3},
                               accepting=[2], dead=[3])
    transform = AutomatonTransform(dfa, onehot=True)
    omega, sigma = torch.tensor([1, 0, 0, 0]), torch.tensor([2, 0, 1, 3])
    env_terminated = torch.tensor([False, True, False, False])
    truncated = torch.tensor([False, False, True, False])
    nxt = dfa.delta[omega, sigma]
    real_terminated = dfa.accepting[nxt] | dfa.dead[nxt] | env_terminated
    real = TensorDict({"automaton_state": omega, "automaton_onehot": torch.eye(4)[omega], "next": {
        "label": sigma, "automaton_state": nxt, "automaton_onehot": torch.eye(4)[nxt],
        "reward": torch.zeros(4, 1), "terminated": real_terminated.unsqueeze(-1),
        "truncated": truncated.unsqueeze(-1), "done": (real_terminated | truncated).unsqueeze(-1)}}, [4])
    cf = counterfactual_transitions(real, transform)
    for q in range(4):
        rows = cf[q * 4:(q + 1) * 4]
        successor = dfa.delta[q, sigma]
        terminated = dfa.accepting[successor] | dfa.dead[successor] | env_terminated
        assert rows["next", "terminated"].squeeze(-1).tolist() == terminated.tolist(), q
        assert rows["next", "done"].squeeze(-1).tolist() == (terminated | truncated).tolist(), q
        assert torch.equal(rows["next", "truncated"].squeeze(-1), truncated)
    by_step = cf["next", "terminated"].reshape(4, 4)  # [ω̃, real step]
    # (A): b only ends the episode from ω̃ = 1 and in the terminal states 2, 3; from ω̃ = 0 it is a no-op
    assert by_step[:, 0].tolist() == [False, True, True, True]
    assert by_step[:, 1].tolist() == [True] * 4  # (B): the env's own termination holds for every ω̃
    assert by_step[:, 2].tolist() == [False, False, True, True]  # (C): truncation is not termination


def test_crm_online_update_is_one_synchronous_update_per_real_transition():
    # Tabular CRM without replay: the |Ω| counterfactuals of each real transition form one
    # summed-loss step, in collection order; replayed by hand from the stored transitions.
    alpha, gamma = 0.5, 0.9
    cfg = QLearningConfig(baseline="crm", target_update="none", replay=False, batch_size=1,
                      lr=alpha, gamma=gamma, total_frames=32, frames_per_batch=32, num_envs=4,
                      init_random_frames=0, eval_every=0, eval_episodes=1)
    result = train(env_factory("dungeon_quest", cfg), cfg)
    table = result.agent.policy[0].module.table.detach()
    stored = result.replay_buffer[:]
    copies = make_env("dungeon_quest", role="teacher").task_dfa().num_states
    assert stored.shape[0] == 32 * copies and result.grad_steps == 32
    expected = torch.zeros_like(table)  # the table's initial value (q_init 0)
    real_major = stored.reshape(copies, 32).transpose(0, 1)
    for row in real_major.unbind(0):  # one real transition: its |Ω| copies at once
        s, w, a = row["position"], row["automaton_state"], row["action"]
        s2, w2 = row["next", "position"], row["next", "automaton_state"]
        r, term = row["next", "reward"].squeeze(-1), row["next", "terminated"].squeeze(-1)
        target = r + gamma * (~term) * expected[s2, w2].max(-1).values
        expected[s, w, a] += alpha * (target - expected[s, w, a])
    torch.testing.assert_close(table, expected, rtol=0, atol=1e-5)
    assert (table != 0).any()


def test_counterfactual_rejects_bad_input():
    dfa = make_env("dungeon_quest").task_dfa()
    from torchrl_automaton.transforms import AutomatonTransform, PotentialAdvice, ProductReward

    with pytest.raises(TypeError, match="AutomatonTransform"):
        counterfactual_transitions(TensorDict({}, [2]), dfa)
    with pytest.raises(ValueError, match="automaton_state"):
        counterfactual_transitions(TensorDict({}, [2]), AutomatonTransform(dfa), [ProductReward(dfa, 0.9)])
    with pytest.raises(ValueError, match="flat"):
        counterfactual_transitions(TensorDict({}, [2, 3]), AutomatonTransform(dfa))
    with pytest.raises(TypeError, match="first of reward_transforms must be the ProductReward"):
        counterfactual_transitions(TensorDict({}, [2]), AutomatonTransform(dfa),
                                   [PotentialAdvice(torch.zeros(25, dfa.num_states), 0.9)])
    real = TensorDict({"automaton_state": torch.tensor([0]), "next": {
        "label": torch.tensor([0]), "terminated": torch.zeros(1, 1, dtype=torch.bool),
        "done": torch.zeros(1, 1, dtype=torch.bool)}}, [1])
    with pytest.raises(ValueError, match="'reward'"):
        counterfactual_transitions(real, AutomatonTransform(dfa), [ProductReward(dfa, 0.9)])


# ---------------------------------------------------------------- evaluation on a scripted policy
# Teacher map:  @...K / .#... / S..C. / ..#.. / ....D ; 0 up, 1 down, 2 left, 3 right.
SCRIPT = [3, 3, 3, 3, 1, 1, 2, 2, 2, 2, 1, 1, 3, 3, 3, 3]  # key, chest, shield, dragon: 16 steps


def _scripted(td):
    # Row 0 follows the script, row 1 bumps the top wall forever.
    t = td["elapsed_steps"].clamp(max=len(SCRIPT) - 1)
    action = torch.tensor(SCRIPT)[t]
    action[1] = 0
    return td.set("action", action)


@pytest.mark.parametrize("wrapped", [False, True])
def test_evaluate_scripted(wrapped):
    base = make_env("dungeon_quest", role="teacher", batch_size=[2])
    env = make_agent_env(base, DQNConfig(), base.task_dfa()) if wrapped else base
    metrics = evaluate(env, _scripted)
    # reward is the env's (+1 at completion), not the product reward, in both cases
    assert metrics == {"success_rate": 0.5, "reward_per_episode": 0.5, "steps_per_episode": (16 + 50) / 2,
                       "reward_per_step": (1 / 16) / 2}


def test_evaluate_means_are_exact_for_any_number_of_episodes():
    # 9 of 10 episodes succeed: the success rate is 9/10 as Python spells it, not float32(0.9) =
    # 0.8999999761..., which a "≥ 90% success" test (frames_to_90, teachers ≥ 90%) would miss.
    base = make_env("dungeon_quest", role="teacher", batch_size=[10])

    def nine_of_ten(td):
        t = td["elapsed_steps"].clamp(max=len(SCRIPT) - 1)
        action = torch.tensor(SCRIPT)[t]
        action[9] = 0  # the last row bumps the top wall
        return td.set("action", action)

    metrics = evaluate(base, nine_of_ten)
    assert metrics["success_rate"] == 0.9 and metrics["success_rate"] >= 0.9
    assert metrics["reward_per_episode"] == 0.9
    assert metrics["steps_per_episode"] == (9 * 16 + 50) / 10
    assert metrics["reward_per_step"] == pytest.approx(0.9 / 16, rel=1e-12)


def test_evaluate_counts_first_episode_only():
    base = make_env("dungeon_quest", role="teacher", batch_size=[2])
    # 100 steps: row 0 succeeds at step 16 and is reset; the rest must not count.
    metrics = evaluate(base, _scripted, max_steps=100)
    assert metrics["steps_per_episode"] == (16 + 50) / 2


# ---------------------------------------------------------------- loss injection, logger
def test_loss_class_is_injectable():
    calls = []

    class RecordingDQNLoss(DQNLoss):
        def __init__(self, value_network, marker, **kwargs):
            super().__init__(value_network, **kwargs)
            self.marker = marker

        def forward(self, tensordict):
            calls.append(self.marker)
            return super().forward(tensordict)

    cfg = DQNConfig(baseline="distill", **TINY)
    result = train(env_factory("dungeon_quest", cfg), cfg, loss_cls=RecordingDQNLoss, loss_kwargs={"marker": "x"})
    assert isinstance(result.agent.loss, RecordingDQNLoss)
    assert calls and set(calls) == {"x"} and len(calls) == result.grad_steps


def test_csv_logger(tmp_path):
    cfg = DQNConfig(**TINY)
    logger = CSVLogger("run", log_dir=str(tmp_path))
    train(env_factory("dungeon_quest", cfg), cfg, logger=logger)
    files = {p.name for p in tmp_path.rglob("*.csv")}
    assert {"success_rate.csv", "reward_per_step.csv"} <= files


# ---------------------------------------------------------------- errors
@pytest.mark.parametrize("algo, field, value, error", [
    ("dqn", "baseline", "magic", ValueError), ("dqn", "num_envs", 0, ValueError),
    ("dqn", "frames_per_batch", 10, ValueError), ("dqn", "lr", -1.0, ValueError), ("dqn", "gamma", 1.5, ValueError),
    ("dqn", "total_frames", 1.5, TypeError), ("dqn", "target_update", "polyak", ValueError),
    ("dqn", "hidden", (), ValueError), ("dqn", "eps_end", 1.5, ValueError), ("qlearning", "q_init", "x", TypeError),
    ("qlearning", "target_update", "soft", ValueError), ("ddpg", "noise", "pink", ValueError),
    ("ddpg", "ou_theta", 0.0, ValueError), ("td3", "ou_theta", "fast", TypeError),
    ("td3", "target_update", "none", ValueError), ("td3", "policy_delay", 0, ValueError),
])
def test_bad_config_names_field(algo, field, value, error):
    cfg = algorithm(algo).config(**{"num_envs": 4, field: value})
    with pytest.raises(error, match=field):
        cfg.validate()


def test_each_algorithm_has_its_own_fields():
    with pytest.raises(ValueError, match="algo must be one of"):
        algorithm("ppo")
    with pytest.raises(TypeError, match="double_dqn"):
        QLearningConfig(double_dqn=True)  # a DQN field: not the table's
    with pytest.raises(TypeError, match="eps_init"):
        TD3Config(eps_init=0.5)
    with pytest.raises(TypeError, match="configured by DQNConfig"):
        TrainConfig(algo="dqn").validate()  # the shared fields alone build no agent
    with pytest.raises(ValueError, match="TD3Config.algo must be one of"):
        TD3Config(algo="ppo").validate()
    assert {f.name for f in dataclasses.fields(TD3Config)} - {f.name for f in dataclasses.fields(DDPGConfig)} == {
        "policy_delay", "policy_noise", "noise_clip"}


def test_bad_inputs():
    cfg = DQNConfig(**TINY)
    base = make_env("dungeon_quest", role="teacher", batch_size=[4])
    with pytest.raises(ValueError, match="eval_env"):
        train(make_agent_env(base, cfg, base.task_dfa()), cfg)
    with pytest.raises(ValueError, match="automaton_onehot"):
        build_agent(base, cfg)  # not wrapped in the AutomatonTransform
    with pytest.raises(ValueError, match="ignore"):
        make_agent_env(base, DQNConfig(baseline="no_automaton"), base.task_dfa())
    with pytest.raises(ValueError, match="distillation loss"):
        distill = DQNConfig(baseline="distill", **TINY)
        train(env_factory("dungeon_quest", distill), distill)
    with pytest.raises(ValueError, match="continuous"):
        cont = TD3Config(target_update="soft", baseline="no_automaton", **TINY)
        build_agent(base, cont)
    with pytest.raises(ValueError, match="num_envs"):
        other = DQNConfig(**{**TINY, "num_envs": 8})
        train(make_agent_env(base, other, base.task_dfa()), other, eval_env=base)


# ---------------------------------------------------------------- integration with the objectives package
def test_distillation_losses_drop_in():
    from torchrl_automaton.objectives import (
        AutomatonQ,
        DistillationDQNLoss,
        DistillationTD3Loss,
    )

    teacher_cfg = QLearningConfig(target_update="none", replay=False, batch_size=1, lr=0.5, **{
        k: v for k, v in TINY.items() if k != "batch_size"})
    teacher = train(env_factory("dungeon_quest", teacher_cfg), teacher_cfg)
    dfa = make_env("dungeon_quest").task_dfa()
    aq = AutomatonQ.from_experience(teacher.replay_buffer[:], teacher.agent.policy[0], dfa.num_states,
                                    dfa.alphabet_size)
    assert int(aq.counts.sum()) == 64

    cfg = QLearningConfig(baseline="distill", target_update="none", replay=False, batch_size=1,
                      lr=0.5, **{k: v for k, v in TINY.items() if k != "batch_size"})
    student = train(env_factory("dungeon_quest", cfg, role="student"), cfg, loss_cls=DistillationDQNLoss,
                    loss_kwargs={"automaton_q": aq, "rho": 0.9})
    assert isinstance(student.agent.loss, DistillationDQNLoss)
    # η counts the (ω, σ) pairs the student trained on: one per gradient step of batch 1
    assert int(student.agent.loss.value_estimator.eta.sum()) == student.grad_steps

    cont = TD3Config(baseline="distill", target_update="soft", **TINY)
    result = train(env_factory("dungeon_quest_continuous", cont, role="student"), cont,
                   loss_cls=DistillationTD3Loss, loss_kwargs={"automaton_q": aq, "rho": 0.9})
    assert isinstance(result.agent.loss, DistillationTD3Loss)


def test_distillation_with_empty_teacher_equals_plain_tabular_step():
    from torchrl_automaton.objectives import AutomatonQ, DistillationDQNLoss

    dfa = make_env("dungeon_quest").task_dfa()
    base = make_env("dungeon_quest", role="teacher", batch_size=[1])
    updates = []
    for distill in (False, True):
        cfg = QLearningConfig(baseline="distill" if distill else "no_distill", target_update="none",
                          lr=0.5, gamma=0.9)
        kwargs = {"loss_cls": DistillationDQNLoss, "loss_kwargs": {
            "automaton_q": AutomatonQ.zeros(dfa.num_states, dfa.alphabet_size), "rho": 0.5}} if distill else {}
        agent = build_agent(make_agent_env(base, cfg, dfa), cfg, **kwargs)
        table = agent.policy[0].module.table
        with torch.no_grad():
            table.copy_(torch.arange(table.numel(), dtype=torch.float).reshape(table.shape) / 1000)
        batch = _transition([7], [1], [2], [0.25], [8], [4], [False])
        batch["next", "label"] = torch.tensor([2])
        agent.update(batch)
        updates.append(table.detach().clone())
    torch.testing.assert_close(updates[0], updates[1], rtol=0, atol=0)


# ---------------------------------------------------------------- checkpoint and resume
class _Crash(RuntimeError):
    pass


class _CrashingLogger:
    """Dies at the evaluation of frame ``at``, after the loop has checkpointed earlier frames."""

    def __init__(self, at: int) -> None:
        self.at = at

    def log_scalar(self, name, value, step=None):
        if step == self.at:
            raise _Crash(step)


@pytest.mark.parametrize("algo, extra", [
    ("qlearning", {"target_update": "none", "replay": False, "batch_size": 1, "lr": 0.5}),
    ("dqn", {"target_update": "hard", "hard_update_period": 3}),
    ("td3", {"target_update": "soft", "init_random_frames": 32}),
])
def test_resume_continues_from_the_checkpoint(algo, extra, tmp_path):
    from torchrl_automaton.trainers import load_checkpoint

    env_name = "dungeon_quest_continuous" if algo == "td3" else "dungeon_quest"
    role = "student" if algo == "td3" else "teacher"
    cfg = algorithm(algo).config(**{**TINY, "total_frames": 160, "eval_every": 16, **extra})
    path = tmp_path / "checkpoint.pt"
    with pytest.raises(_Crash):
        train(env_factory(env_name, cfg, role), cfg, checkpoint_path=path, checkpoint_every=64,
              logger=_CrashingLogger(at=96))
    saved = load_checkpoint(path)["counters"]
    assert saved["frames"] == 64 and [m["frames"] for m in saved["metrics"]] == [0, 16, 32, 48, 64]

    resumed = train(env_factory(env_name, cfg, role), cfg, checkpoint_path=path, resume=True)
    frames = [m["frames"] for m in resumed.metrics]
    assert frames == list(range(0, 161, 16))  # every evaluation once, none lost
    assert resumed.metrics[:5] == saved["metrics"]
    assert resumed.frames == 160 and len(resumed.replay_buffer) == 160
    uninterrupted = train(env_factory(env_name, cfg, role), cfg)
    assert resumed.grad_steps == uninterrupted.grad_steps
    assert load_checkpoint(path)["counters"]["frames"] == 160


def test_resume_refuses_another_configuration(tmp_path):
    cfg = DQNConfig(**TINY)
    path = tmp_path / "checkpoint.pt"
    train(env_factory("dungeon_quest", cfg), cfg, checkpoint_path=path)
    other = DQNConfig(**{**TINY, "lr": 0.1})
    with pytest.raises(ValueError, match=r"lr: 0.001 → 0.1"):
        train(env_factory("dungeon_quest", other), other, checkpoint_path=path, resume=True)
    (tmp_path / "junk.pt").write_bytes(b"not a checkpoint")
    with pytest.raises(ValueError, match="junk.pt"):
        train(env_factory("dungeon_quest", cfg), cfg, checkpoint_path=tmp_path / "junk.pt", resume=True)
    with pytest.raises(ValueError, match="checkpoint_path"):
        train(env_factory("dungeon_quest", cfg), cfg, resume=True)


def test_resume_refuses_a_checkpoint_of_another_identity_and_logs_each_write(tmp_path):
    cfg = DQNConfig(**TINY)
    path = tmp_path / "checkpoint.pt"

    def digest(file):
        return hashlib.sha256(file.read_bytes()).hexdigest()

    class Log:
        def __init__(self):
            self.calls = []

        def writing(self, sha256):
            self.calls.append(("writing", sha256, digest(path) if path.exists() else None))

        def written(self, sha256):
            self.calls.append(("written", sha256, digest(path)))

    log = Log()
    train(env_factory("dungeon_quest", cfg), cfg, checkpoint_path=path, checkpoint_identity={"dataset": "a" * 64},
          checkpoint_log=log)
    # told each digest before the file holds it, and after
    assert [c[0] for c in log.calls] == ["writing", "written"] and log.calls[0][2] is None
    assert log.calls[1][1] == log.calls[1][2] == digest(path)
    with pytest.raises(ValueError, match=r"another run's inputs \(dataset: 'a+' → 'b+'\)"):
        train(env_factory("dungeon_quest", cfg), cfg, checkpoint_path=path, resume=True,
              checkpoint_identity={"dataset": "b" * 64})
    train(env_factory("dungeon_quest", cfg), cfg, checkpoint_path=tmp_path / "bare.pt")  # saved without one
    with pytest.raises(ValueError, match="does not record what it was trained from"):
        train(env_factory("dungeon_quest", cfg), cfg, checkpoint_path=tmp_path / "bare.pt", resume=True,
              checkpoint_identity={"dataset": "b" * 64})


@pytest.mark.parametrize("baseline", ["no_distill", "crm"])
def test_keep_experience_false_learns_the_same_without_a_buffer(baseline, tmp_path):
    cfg = QLearningConfig(**{**TINY, "total_frames": 160, "eval_every": 32}, baseline=baseline,
                          target_update="none", replay=False, lr=0.5)
    kept = train(env_factory("dungeon_quest", cfg), cfg)
    path = tmp_path / "checkpoint.pt"
    lean = train(env_factory("dungeon_quest", cfg), cfg, keep_experience=False, checkpoint_path=path)
    assert lean.replay_buffer is None and len(kept.replay_buffer) == 160 * (8 if baseline == "crm" else 1)
    assert lean.metrics == kept.metrics and lean.grad_steps == kept.grad_steps
    torch.testing.assert_close(lean.agent.loss.state_dict(), kept.agent.loss.state_dict(), rtol=0, atol=0)
    from torchrl_automaton.trainers import load_checkpoint
    assert load_checkpoint(path)["buffer"] is None
    # a run that keeps experience cannot resume from one that kept none (its agent is left as built)
    agent = build_agent(env_factory("dungeon_quest", cfg)(cfg.num_envs, cfg.seed), cfg)
    before = {k: v.clone() for k, v in agent.loss.state_dict().items()}
    with pytest.raises(ValueError, match="kept no experience"):
        train(env_factory("dungeon_quest", cfg), cfg, agent=agent, checkpoint_path=path, resume=True)
    torch.testing.assert_close(agent.loss.state_dict(), before, rtol=0, atol=0)
    with pytest.raises(TypeError, match="keep_experience must be a bool"):
        train(env_factory("dungeon_quest", cfg), cfg, keep_experience=0)


@pytest.mark.parametrize("kept_before", [False, True])
def test_resume_without_experience_continues_from_the_checkpoint(kept_before, tmp_path):
    # the student stage: keep_experience=False, resuming its own checkpoint or one written with a buffer
    cfg = QLearningConfig(**{**TINY, "total_frames": 160, "eval_every": 16}, target_update="none", replay=False,
                          lr=0.5)
    path = tmp_path / "checkpoint.pt"
    with pytest.raises(_Crash):
        train(env_factory("dungeon_quest", cfg), cfg, checkpoint_path=path, checkpoint_every=64,
              logger=_CrashingLogger(at=96), keep_experience=kept_before)
    from torchrl_automaton.trainers import load_checkpoint
    assert (load_checkpoint(path)["buffer"] is not None) == kept_before
    resumed = train(env_factory("dungeon_quest", cfg), cfg, checkpoint_path=path, resume=True, keep_experience=False)
    assert [m["frames"] for m in resumed.metrics] == list(range(0, 161, 16)) and resumed.replay_buffer is None
    assert resumed.grad_steps == train(env_factory("dungeon_quest", cfg), cfg).grad_steps


def test_keep_experience_false_keeps_a_replay_agents_buffer():
    cfg = DQNConfig(**TINY)
    assert len(train(env_factory("dungeon_quest", cfg), cfg, keep_experience=False).replay_buffer) == 64


def _round_trip_agent(algo: str, distill: bool, seed: int):
    """A fresh agent of ``algo`` on Dungeon Quest (its networks from torch seed ``seed``) and its env."""
    from torchrl_automaton.objectives import AutomatonQ, DistillationDQNLoss, DistillationTD3Loss

    continuous = algo in ("ddpg", "td3")
    schedule = {"target_update": "soft", "noise_frames": 100} if continuous else {
        "target_update": "hard", "hard_update_period": 3, "eps_frames": 100}
    cfg = algorithm(algo).config(baseline="distill" if distill else "no_distill", **schedule)
    base = make_env("dungeon_quest_continuous" if continuous else "dungeon_quest",
                    role="student" if continuous else "teacher", batch_size=[4], seed=0)
    dfa = base.task_dfa()
    env = make_agent_env(base, cfg, dfa)
    kwargs = {}
    if distill:
        teacher = AutomatonQ.zeros(dfa.num_states, dfa.alphabet_size)
        teacher.update(TensorDict({"automaton_state": torch.arange(dfa.num_states),
                                   ("next", "label"): torch.arange(dfa.num_states) % dfa.alphabet_size},
                                  [dfa.num_states]), torch.linspace(-1, 1, dfa.num_states))
        kwargs = {"loss_cls": DistillationTD3Loss if continuous else DistillationDQNLoss,
                  "loss_kwargs": {"automaton_q": teacher, "rho": 0.9}}
    torch.manual_seed(seed)
    return build_agent(env, cfg, **kwargs), env, cfg


def _assert_same_state(a, b, path="state"):
    """Recursive equality of (nested) state dicts: tensors bit for bit, everything else by ==."""
    if isinstance(a, torch.Tensor):
        assert isinstance(b, torch.Tensor) and a.dtype == b.dtype and torch.equal(a, b), path
    elif isinstance(a, dict):
        assert isinstance(b, dict) and a.keys() == b.keys(), (path, sorted(map(str, a)), sorted(map(str, b)))
        for key in a:
            _assert_same_state(a[key], b[key], f"{path}[{key!r}]")
    elif isinstance(a, (list, tuple)):
        assert isinstance(b, (list, tuple)) and len(a) == len(b), path
        for i, (x, y) in enumerate(zip(a, b)):
            _assert_same_state(x, y, f"{path}[{i}]")
    else:
        assert a == b, (path, a, b)


def _differs(a, b) -> bool:
    try:
        _assert_same_state(a, b)
    except AssertionError:
        return True
    return False


@pytest.mark.parametrize("algo, distill", [("dqn", True), ("td3", False), ("td3", True)])
def test_checkpoint_round_trip_restores_every_piece(algo, distill, tmp_path):
    # Save a trained agent, restore it into one built from another seed, and compare every piece
    # a checkpoint claims to hold (trainers/checkpoint.py's docstring), then one more update.
    from torchrl.data import LazyTensorStorage, TensorDictReplayBuffer

    from torchrl_automaton.trainers.checkpoint import load_checkpoint, restore_checkpoint, save_checkpoint

    agent, env, cfg = _round_trip_agent(algo, distill, seed=0)
    batch = env.rollout(8, break_when_any_done=False).reshape(-1)
    for step in range(5):  # 5 steps: the hard updater (period 3) is mid-period, TD3's actor has stepped
        agent.update(batch.clone(), step)
    agent.exploration.step(40)  # ε / σ part-way down its 100-frame schedule
    buffer = TensorDictReplayBuffer(storage=LazyTensorStorage(64), batch_size=8)
    buffer.extend(batch)
    counters = {"frames": 40, "grad_steps": 5, "metrics": [{"frames": 0, "success_rate": 0.0}], "last_eval": 0}
    path = tmp_path / "checkpoint.pt"
    torch.manual_seed(1234)
    save_checkpoint(path, cfg, agent, buffer, counters)
    draws_after_save = torch.rand(8)

    fresh, _, _ = _round_trip_agent(algo, distill, seed=1)
    fresh_buffer = TensorDictReplayBuffer(storage=LazyTensorStorage(64), batch_size=8)
    pieces = {
        "loss": lambda a: a.loss.state_dict(),
        "optimizers": lambda a: [opt.state_dict() for opt, _, _ in a.optimizers],
        "exploration": lambda a: a.exploration.state_dict(),
        "updater counter": lambda a: getattr(a.target_updater, "counter", None),
    }
    # every piece differs before the restore (else comparing it afterwards proves nothing)
    for name, get in pieces.items():
        if name != "updater counter" or algo == "dqn":
            assert _differs(get(agent), get(fresh)), name
    if distill:
        assert not torch.equal(fresh.loss.value_estimator.eta, agent.loss.value_estimator.eta)
    target = "target_value_network_params" if algo == "dqn" else "target_qvalue_network_params"
    assert any(k.startswith(target) for k in agent.loss.state_dict())  # the target nets are in the loss's state

    torch.manual_seed(999)  # another RNG state, which the restore must replace
    restored = restore_checkpoint(load_checkpoint(path), cfg, fresh, fresh_buffer)
    assert torch.equal(torch.rand(8), draws_after_save)
    assert restored == counters
    for name, get in pieces.items():
        _assert_same_state(get(agent), get(fresh), name)
    if distill:
        assert torch.equal(fresh.loss.value_estimator.eta, agent.loss.value_estimator.eta)
        assert int(fresh.loss.value_estimator.eta.sum()) == 5 * batch.shape[0]
    assert len(fresh_buffer) == len(buffer)
    _assert_same_state(fresh_buffer[:].to_dict(), buffer[:].to_dict(), "buffer")

    # the restored agent continues as the saved one would: same loss, same parameters (Adam's moments)
    for step in (5, 6):
        torch.manual_seed(step)
        expected = agent.update(batch.clone(), step)
        torch.manual_seed(step)
        assert fresh.update(batch.clone(), step) == expected
    _assert_same_state(agent.loss.state_dict(), fresh.loss.state_dict(), "loss after two more updates")


def test_load_checkpoint_refuses_other_files(tmp_path):
    from torchrl_automaton.trainers import load_checkpoint

    with pytest.raises(ValueError, match="does not exist"):
        load_checkpoint(tmp_path / "missing.pt")
    torch.save({"format": "something else", "version": 1}, tmp_path / "foreign.pt")
    with pytest.raises(ValueError, match="not a torchrl_automaton training checkpoint"):
        load_checkpoint(tmp_path / "foreign.pt")
    torch.save({"format": "torchrl_automaton.train_checkpoint", "version": 99}, tmp_path / "future.pt")
    with pytest.raises(ValueError, match="version 99"):
        load_checkpoint(tmp_path / "future.pt")


def test_crm_keeps_the_reward_terms_added_after_the_automaton_on_every_counterfactual_row():
    from torchrl_automaton.automata import DFA
    from torchrl_automaton.transforms import AutomatonTransform, ProductReward

    dfa = DFA.from_transitions(3, ("none", "a", "b"), {(0, 1): 1, (1, 2): 2}, accepting=[2])
    automaton, reward = AutomatonTransform(dfa), ProductReward(dfa, 0.99, step_cost=0.1)
    omega, sigma = torch.tensor([0, 1]), torch.tensor([2, 0])
    bonus = torch.tensor([0.25, -0.5])  # e.g. a state-dependent term a later reward transform added
    table = reward.symbol_table()
    real_product = table[omega, sigma]
    batch = TensorDict({"automaton_state": omega, "next": {
        "label": sigma, "automaton_state": dfa.delta[omega, sigma], "reward": (real_product + bonus).unsqueeze(-1),
        "env_reward": torch.zeros(2, 1),
        "terminated": torch.zeros(2, 1, dtype=torch.bool), "done": torch.zeros(2, 1, dtype=torch.bool)}}, [2])
    out = counterfactual_transitions(batch, automaton, [reward])
    expected = table[out["automaton_state"], sigma.repeat(3)] + bonus.repeat(3)
    assert torch.allclose(out["next", "reward"].squeeze(-1), expected)
    real = out["automaton_state"] == omega.repeat(3)
    assert torch.allclose(out["next", "reward"][real].squeeze(-1), batch["next", "reward"].squeeze(-1))


def test_a_checkpoint_of_the_flat_config_resumes_and_a_changed_field_still_refuses(tmp_path):
    # Checkpoints written before each algorithm had its own node hold every algorithm's fields.
    from torchrl.data import LazyTensorStorage, TensorDictReplayBuffer

    from torchrl_automaton.trainers.checkpoint import load_checkpoint, restore_checkpoint, save_checkpoint

    agent, _, cfg = _round_trip_agent("dqn", False, seed=0)
    buffer = TensorDictReplayBuffer(storage=LazyTensorStorage(8), batch_size=4)
    counters = {"frames": 0, "grad_steps": 0, "metrics": [], "last_eval": 0}
    save_checkpoint(tmp_path / "c.pt", cfg, agent, buffer, counters)
    state = load_checkpoint(tmp_path / "c.pt")
    state["config"] |= {"noise_sigma_init": 0.5, "policy_delay": 2, "q_init": 0.0}  # other algorithms' fields
    restore_checkpoint(state, cfg, agent, buffer)
    state["config"] |= {"unknown_field": 1}  # not any algorithm's: a real difference
    with pytest.raises(ValueError, match="unknown_field"):
        restore_checkpoint(state, cfg, agent, buffer)
    state["config"].pop("unknown_field")
    state["config"]["eps_end"] = 0.5
    with pytest.raises(ValueError, match="eps_end"):
        restore_checkpoint(state, cfg, agent, buffer)
