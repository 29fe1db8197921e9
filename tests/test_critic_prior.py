"""``fit_critic_prior`` / ``fit_actor_prior`` / ``clone_teacher_policy``: a DDPG/TD3 student starts from the
teacher's lifted table."""

from __future__ import annotations

import dataclasses

import pytest
import torch
from torchrl.data import Categorical

from torchrl_automaton.envs import make_env
from torchrl_automaton.objectives import clone_teacher_policy, fit_actor_prior, fit_critic_prior, teacher_state_values
from torchrl_automaton.surrogate import GridDiscretization, PrototypeActions
from torchrl_automaton.trainers import TabularQ, algorithm, build_agent, make_agent_env

torch.set_num_threads(1)


def agent(algo: str):
    torch.manual_seed(0)  # the networks' initialisation, whatever ran before
    cfg = algorithm(algo).config(target_update="soft", hidden=(64, 64))
    base = make_env("dungeon_quest_continuous", batch_size=[2], seed=0)
    env = make_agent_env(base, cfg, base.task_dfa())
    return build_agent(env, cfg), env


def critic_values(loss, observation, omega, action, target=False):
    from tensordict import TensorDict

    if hasattr(loss, "qvalue_network"):
        net, params = loss.qvalue_network, (loss.target_qvalue_network_params if target else loss.qvalue_network_params)
        sets = [params[i] for i in range(params.shape[0])]
    else:
        net, params = loss.value_network, (loss.target_value_network_params if target else loss.value_network_params)
        sets = [params]
    td = TensorDict({"observation": observation, "automaton_onehot": torch.eye(8)[omega], "action": action},
                    [observation.shape[0]])
    out = []
    for weights in sets:
        with weights.to_module(net), torch.no_grad():
            out.append(net(td.clone())["state_action_value"].squeeze(-1))
    return out


@pytest.mark.parametrize("algo", ["td3", "ddpg"])
def test_critics_and_targets_fit_the_lifted_state_values(algo):
    student, env = agent(algo)
    phi = GridDiscretization((5, 5), high=(10.0, 10.0))
    positions = torch.rand(2000, 2, generator=torch.Generator().manual_seed(1)) * 10
    observation = positions / 10
    cells = phi(positions)
    # A smooth value landscape per ω over the 5×5 cells, as a teacher's would be.
    rows, cols = torch.arange(25) // 5, torch.arange(25) % 5
    values = torch.stack([(1 - ((rows - w % 5).abs() + (cols - w // 2).abs()) / 8.0) for w in range(8)], -1)
    actor_before = [p.detach().clone() for p in student.loss.actor_network_params.values(True, True)]
    mse = fit_critic_prior(student.loss, observation, cells, values, env.action_spec[0], steps=2000)
    assert mse < 0.01
    probe = torch.randint(0, 2000, (256,), generator=torch.Generator().manual_seed(2))
    omega = torch.randint(0, 8, (256,), generator=torch.Generator().manual_seed(3))
    goal = values[cells[probe], omega]
    for action in (torch.zeros(256, 2), torch.ones(256, 2), -torch.ones(256, 2)):
        online = critic_values(student.loss, observation[probe], omega, action)
        target = critic_values(student.loss, observation[probe], omega, action, target=True)
        assert len(online) == (2 if algo == "td3" else 1)
        for q, t in zip(online, target):
            assert (q - goal).abs().mean() < 0.1
            torch.testing.assert_close(q, t)  # the targets start where the critics do
    # only the critics were fitted
    for before, after in zip(actor_before, student.loss.actor_network_params.values(True, True)):
        assert torch.equal(before, after)


def directional_table() -> torch.Tensor:
    """A teacher table [25 cells, 8 ω, 4 directions]: ω prefers direction ω % 4, by a margin that
    grows along the grid's columns."""
    cols = (torch.arange(25) % 5).float()
    table = torch.zeros(25, 8, 4)
    for w in range(8):
        table[:, w] = 0.2 * cols.unsqueeze(-1) / 4
        table[:, w, w % 4] += 0.5 + 0.1 * cols / 4
    return table


def dataset_states(n=2000):
    positions = torch.rand(n, 2, generator=torch.Generator().manual_seed(1)) * 10
    return positions / 10, GridDiscretization((5, 5), high=(10.0, 10.0))(positions)


@pytest.mark.parametrize("algo", ["td3", "ddpg"])
def test_critics_fit_the_lifted_table_and_the_actor_turns_greedy_on_it(algo):
    student, env = agent(algo)
    observation, cells = dataset_states()
    table, phi_a = directional_table(), PrototypeActions.grid_directions()
    mse = fit_critic_prior(student.loss, observation, cells, table, env.action_spec[0], action_abstraction=phi_a,
                           steps=3000)
    assert mse < 0.01
    probe = torch.randint(0, 2000, (256,), generator=torch.Generator().manual_seed(2))
    omega = torch.randint(0, 8, (256,), generator=torch.Generator().manual_seed(3))
    for direction, action in enumerate(0.7 * phi_a.prototypes.float()):  # well inside each direction's sector
        goal = table[cells[probe], omega, direction]
        for q in critic_values(student.loss, observation[probe], omega, action.expand(256, 2)):
            assert (q - goal).abs().mean() < 0.1, direction
    critic_before = [p.detach().clone() for p in critic_parameters(student.loss)]
    grad_before = [None if p.grad is None else p.grad.clone() for p in critic_parameters(student.loss)]
    q = fit_actor_prior(student.loss, observation, cells, 8, steps=1000)
    assert q > 0.5                                         # the preferred direction's value, not an average
    from tensordict import TensorDict

    td = TensorDict({"observation": observation[probe], "automaton_onehot": torch.eye(8)[omega]}, [256])
    with student.loss.actor_network_params.to_module(student.loss.actor_network), torch.no_grad():
        chosen = phi_a(student.loss.actor_network(td.clone())["action"])
    # it acts as the lifted teacher would (chance: 0.25); misses sit near the sectors' edges
    assert (chosen == omega % 4).float().mean() > 0.8
    if algo == "td3":                                      # the delayed actor starts where the actor is
        for online, delayed in zip(student.loss.actor_network_params.values(True, True),
                                   student.loss.target_actor_network_params.values(True, True)):
            torch.testing.assert_close(online, delayed)
    for before, after in zip(critic_before, critic_parameters(student.loss)):
        assert torch.equal(before, after)                  # the actor's fit leaves the critic alone
    for before, p in zip(grad_before, critic_parameters(student.loss)):  # nor its .grad (the critic fit's)
        assert (before is None and p.grad is None) or torch.equal(before, p.grad)


@pytest.mark.parametrize("algo", ["td3", "ddpg"])
def test_the_cloned_actor_executes_the_teachers_greedy_actions(algo):
    student, env = agent(algo)
    observation, cells = dataset_states()
    phi_a = PrototypeActions.grid_directions()
    # the greedy direction varies by ω and turns between the grid's left and right parts
    table = torch.zeros(25, 8, 4)
    greedy = ((torch.arange(25) % 5 >= 3).long().unsqueeze(-1) + torch.arange(8)) % 4
    table.scatter_(-1, greedy.unsqueeze(-1), 1.0)
    critic_before = [p.detach().clone() for p in critic_parameters(student.loss)]
    prototypes = 0.8 * phi_a.prototypes
    mse = clone_teacher_policy(student.loss, observation, cells, table, prototypes, steps=3000)
    assert mse < 0.05
    from tensordict import TensorDict

    inner = ((observation * 10) % 2 - 1).abs().amax(-1) < 0.6  # away from the cells' borders
    probe = inner.nonzero().view(-1)[:256]
    omega = torch.randint(0, 8, (len(probe),), generator=torch.Generator().manual_seed(3))
    td = TensorDict({"observation": observation[probe], "automaton_onehot": torch.eye(8)[omega]}, [len(probe)])
    with student.loss.actor_network_params.to_module(student.loss.actor_network), torch.no_grad():
        action = student.loss.actor_network(td.clone())["action"]
    assert (phi_a(action) == greedy[cells[probe], omega]).float().mean() > 0.9  # chance: 0.25
    assert (action.norm(dim=-1) - 0.8).abs().mean() < 0.15  # the prototype's length, not only its sector
    if algo == "td3":
        for online, delayed in zip(student.loss.actor_network_params.values(True, True),
                                   student.loss.target_actor_network_params.values(True, True)):
            torch.testing.assert_close(online, delayed)
    for before, after in zip(critic_before, critic_parameters(student.loss)):
        assert torch.equal(before, after)


def test_clone_refuses_bad_inputs():
    student, _ = agent("td3")
    obs, cells, table = torch.rand(10, 2), torch.zeros(10, dtype=torch.long), torch.zeros(25, 8, 4)
    prototypes = PrototypeActions.grid_directions().prototypes
    with pytest.raises(TypeError, match="DDPGLoss or TD3Loss"):
        clone_teacher_policy(torch.nn.Linear(2, 2), obs, cells, table, prototypes)
    with pytest.raises(TypeError, match="teacher_table"):
        clone_teacher_policy(student.loss, obs, cells, table[..., 0], prototypes)
    for bad in (prototypes.long(), prototypes.tolist()):
        with pytest.raises(TypeError, match=r"prototypes must be a float tensor \[4, \*action_shape\]"):
            clone_teacher_policy(student.loss, obs, cells, table, bad)
    for bad in (prototypes[:3], prototypes[:, 0], prototypes * float("nan")):
        with pytest.raises(ValueError, match=r"prototypes must be a finite float tensor \[4, \*action_shape\]"):
            clone_teacher_policy(student.loss, obs, cells, table, bad)
    with pytest.raises(ValueError, match=r"actor's 'action' has shape \[2\] per state, the prototypes \[3\]"):
        clone_teacher_policy(student.loss, obs, cells, table, torch.zeros(4, 3), steps=1)
    with pytest.raises(ValueError, match=r"abstract_state must lie in \[0, 25\)"):
        clone_teacher_policy(student.loss, obs, cells + 25, table, prototypes)
    with pytest.raises(ValueError, match="actor reads"):
        clone_teacher_policy(student.loss, obs, cells, table, prototypes, onehot_key="task_flags")


def critic_parameters(loss):
    params = loss.qvalue_network_params if hasattr(loss, "qvalue_network") else loss.value_network_params
    return list(params.values(True, True))


def test_teacher_state_values_are_the_max_over_actions():
    table = torch.randn(25, 8, 4, generator=torch.Generator().manual_seed(0))
    values = teacher_state_values(table)
    assert values.shape == (25, 8)
    torch.testing.assert_close(values, table.max(-1).values)
    module = TabularQ((25, 8), 4)
    with torch.no_grad():
        module.table.copy_(table)
    torch.testing.assert_close(teacher_state_values(module), values)
    with pytest.raises(TypeError, match="table"):
        teacher_state_values(torch.zeros(25, 8))


def test_every_abstract_state_weighs_the_same():
    from torchrl_automaton.objectives.critic_prior import balanced_sampler

    cells = torch.tensor([5] * 900 + [2] * 90 + [9] * 10)
    rows = balanced_sampler(cells)(30_000, torch.Generator().manual_seed(0))
    share = torch.bincount(cells[rows], minlength=10)[[2, 5, 9]].float() / 30_000
    torch.testing.assert_close(share, torch.full((3,), 1 / 3), atol=0.02, rtol=0)
    # within a cell, every state is drawn
    assert set(rows[cells[rows] == 9].tolist()) == set(range(990, 1000))


def test_bad_inputs_are_refused():
    student, env = agent("td3")
    spec = env.action_spec[0]
    obs, cells, values = torch.rand(10, 2), torch.zeros(10, dtype=torch.long), torch.zeros(25, 8)
    with pytest.raises(TypeError, match="DDPGLoss or TD3Loss"):
        fit_critic_prior(torch.nn.Linear(2, 2), obs, cells, values, spec)
    with pytest.raises(TypeError, match="abstract_state"):
        fit_critic_prior(student.loss, obs, cells.float(), values, spec)
    with pytest.raises(ValueError, match=r"abstract_state must lie in \[0, 25\)"):
        fit_critic_prior(student.loss, obs, cells + 25, values, spec)
    with pytest.raises(TypeError, match="observation"):
        fit_critic_prior(student.loss, obs.long(), cells, values, spec)
    with pytest.raises(TypeError, match="Bounded"):
        fit_critic_prior(student.loss, obs, cells, values, Categorical(4))
    with pytest.raises(ValueError, match="steps"):
        fit_critic_prior(student.loss, obs, cells, values, spec, steps=0)
    with pytest.raises(ValueError, match="critic reads"):
        fit_critic_prior(student.loss, obs, cells, values, spec, onehot_key="task_flags")
    table, phi_a = torch.zeros(25, 8, 4), PrototypeActions.grid_directions()
    with pytest.raises(ValueError, match="needs action_abstraction"):
        fit_critic_prior(student.loss, obs, cells, table, spec)
    with pytest.raises(ValueError, match="take none"):
        fit_critic_prior(student.loss, obs, cells, values, spec, action_abstraction=phi_a)
    with pytest.raises(TypeError, match="teacher_values"):
        fit_critic_prior(student.loss, obs, cells, torch.zeros(25), spec)
    with pytest.raises(ValueError, match=r"action_abstraction must map .* \[0, 3\)"):
        fit_critic_prior(student.loss, obs, cells, table[..., :3], spec, action_abstraction=phi_a, steps=1)
    floats = r"action_abstraction must map .* got torch.float32 \[256\] with values \[0\.0\]"
    with pytest.raises(ValueError, match=floats):
        fit_critic_prior(student.loss, obs, cells, table, spec, action_abstraction=lambda a: a[:, 0].abs() * 0, steps=1)
    with pytest.raises(TypeError, match="DDPGLoss or TD3Loss"):
        fit_actor_prior(torch.nn.Linear(2, 2), obs, cells, 8)
    for bad in (0, True, 8.0):
        with pytest.raises(ValueError, match="num_automaton_states"):
            fit_actor_prior(student.loss, obs, cells, bad)
    with pytest.raises(ValueError, match=r"abstract_state must lie in \[0, ∞\)"):
        fit_actor_prior(student.loss, obs, cells - 1, 8)
    with pytest.raises(ValueError, match="actor reads"):
        fit_actor_prior(student.loss, obs, cells, 8, onehot_key="task_flags")


def test_the_lifted_start_clones_or_ascends_as_the_config_says(monkeypatch):
    from torchrl_automaton.trainers.algorithms import ddpg
    from torchrl_automaton.trainers.registry import TeacherStart

    calls = []  # the fits themselves are tested above; here which ones the start runs, with what
    monkeypatch.setattr(ddpg, "fit_critic_prior", lambda *a, **k: calls.append(("critic", k)) or 0.01)
    monkeypatch.setattr(ddpg, "fit_actor_prior", lambda *a, **k: calls.append(("ascent", k)) or 0.5)
    monkeypatch.setattr(ddpg, "clone_teacher_policy", lambda *a, **k: calls.append(("clone", a[4])) or 0.02)
    observation, cells = dataset_states(500)
    phi_a = PrototypeActions.grid_directions()
    start = TeacherStart(table=directional_table(), automaton_q=None, state_abstraction=None, action_abstraction=phi_a,
                         observation=observation, cells=cells, seed=3, actor_start="clone")
    student, env = agent("td3")
    assert ddpg.lifted_start(student, start, env) == {"critic_prior": {"mse": 0.01, "states": 500,
                                                                      "actor_clone_mse": 0.02}}
    assert [c[0] for c in calls] == ["critic", "clone"] and calls[1][1] is phi_a.prototypes
    assert calls[0][1]["action_abstraction"] is phi_a and calls[0][1]["seed"] == 3
    calls.clear()
    figures = ddpg.lifted_start(student, dataclasses.replace(start, actor_start="ascent"), env)
    assert figures == {"critic_prior": {"mse": 0.01, "states": 500, "actor_q": 0.5}}
    assert [c[0] for c in calls] == ["critic", "ascent"]
    sector = dataclasses.replace(start, action_abstraction=lambda a: phi_a(a))  # a φ_a without prototypes
    with pytest.raises(ValueError, match="actor_start='clone' needs prototype actions"):
        ddpg.lifted_start(student, sector, env)
