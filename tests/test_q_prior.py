"""``fit_q_prior``: a DQN student's Q-network starts from the teacher's table lifted through φ_s."""

from __future__ import annotations

import pytest
import torch
from tensordict import TensorDict

from torchrl_automaton.envs import make_env
from torchrl_automaton.objectives import fit_q_prior
from torchrl_automaton.surrogate import GridCoarsening
from torchrl_automaton.trainers import algorithm, build_agent, make_agent_env

torch.set_num_threads(1)


def dqn_agent(target_update="soft", algo="dqn"):
    torch.manual_seed(0)
    cfg = algorithm(algo).config(target_update=target_update, **({"hidden": (64, 64)} if algo == "dqn" else {}))
    base = make_env("dungeon_quest", batch_size=[2], seed=0)
    env = make_agent_env(base, cfg, base.task_dfa())
    return build_agent(env, cfg), base


def lifted_problem(base):
    """Every cell of the 10×10 map, its observation, its 5×5 cell, and a teacher table over those."""
    positions = torch.arange(100)  # the flat cell index, as the dataset's "position"
    observation = base.dynamics.observe(positions)
    cells = GridCoarsening((10, 10), 2)(positions)
    table = torch.rand(25, 8, 4, generator=torch.Generator().manual_seed(1))
    return observation, cells, table


def q_values(loss, observation, omega, target=False):
    params = loss.target_value_network_params if target else loss.value_network_params
    td = TensorDict({"observation": observation, "automaton_onehot": torch.eye(8)[omega]}, [observation.shape[0]])
    with params.to_module(loss.value_network), torch.no_grad():
        return loss.value_network(td)["action_value"]


def test_the_network_and_its_target_fit_the_lifted_table():
    student, base = dqn_agent()
    observation, cells, table = lifted_problem(base)
    mse = fit_q_prior(student.loss, observation, cells, table, steps=3000)
    assert mse < 0.01
    omega = torch.arange(8).repeat_interleave(100)
    states = torch.arange(100).repeat(8)
    q = q_values(student.loss, observation[states], omega)
    goal = table[cells[states], omega]
    assert (q - goal).abs().mean() < 0.05
    # greedy on the teacher where the teacher's preference is clear
    margin = goal.topk(2, -1).values
    clear = margin[:, 0] - margin[:, 1] > 0.1
    assert (q.argmax(-1) == goal.argmax(-1))[clear].float().mean() > 0.95
    torch.testing.assert_close(q_values(student.loss, observation[states], omega, target=True), q)


def test_action_abstraction_reorders_the_teacher_columns():
    student, base = dqn_agent()
    observation, cells, table = lifted_problem(base)
    reverse = lambda a: 3 - a  # noqa: E731 — the student's action a is the teacher's 3 − a
    fit_q_prior(student.loss, observation, cells, table, action_abstraction=reverse, steps=3000)
    q = q_values(student.loss, observation, torch.zeros(100, dtype=torch.long))
    assert (q - table[cells, 0].flip(-1)).abs().mean() < 0.05


def test_bad_inputs_are_refused():
    student, base = dqn_agent()
    observation, cells, table = lifted_problem(base)
    with pytest.raises(TypeError, match="DQNLoss"):
        fit_q_prior(torch.nn.Linear(2, 2), observation, cells, table)
    with pytest.raises(TypeError, match="teacher_table"):
        fit_q_prior(student.loss, observation, cells, table[..., 0])
    with pytest.raises(ValueError, match=r"abstract_state must lie in \[0, 25\)"):
        fit_q_prior(student.loss, observation, cells + 25, table)
    with pytest.raises(ValueError, match="the student has 4 actions and teacher_table 3: pass action_abstraction"):
        fit_q_prior(student.loss, observation, cells, table[..., :3])
    with pytest.raises(ValueError, match=r"4 actions must map to teacher actions in \[0, 3\)"):
        fit_q_prior(student.loss, observation, cells, table[..., :3], action_abstraction=lambda a: a)
    with pytest.raises(ValueError, match="one-hot of width 5"):
        fit_q_prior(student.loss, observation, cells, table[:, :5])
    with pytest.raises(ValueError, match=r"got \[1, 2, 3, 4\]"):
        fit_q_prior(student.loss, observation, cells, table, action_abstraction=lambda a: a + 1)
    with pytest.raises(ValueError, match="steps"):
        fit_q_prior(student.loss, observation, cells, table, steps=0)
    with pytest.raises(ValueError, match="Q-network reads"):
        fit_q_prior(student.loss, observation, cells, table, onehot_key="task_flags")
    tabular, _ = dqn_agent(target_update="none", algo="qlearning")
    with pytest.raises(ValueError, match="init_table_from_automaton_q"):
        fit_q_prior(tabular.loss, observation, cells, table)


class _TableNet(torch.nn.Module):
    """Q(s, ω) = table[s, ω] for a one-hot observation s: a network that is exactly a table."""

    def __init__(self, table: torch.Tensor) -> None:
        super().__init__()
        self.table = torch.nn.Parameter(table.clone())

    def forward(self, observation, onehot):
        return torch.einsum("ns,nq,sqa->na", observation, onehot, self.table)


def _table_loss(table):
    from tensordict.nn import TensorDictModule, TensorDictSequential
    from torchrl.data import Categorical
    from torchrl.modules import QValueModule
    from torchrl.objectives import DQNLoss

    value = TensorDictModule(_TableNet(table), ["observation", "automaton_onehot"], ["action_value"])
    spec = Categorical(table.shape[-1])
    return DQNLoss(TensorDictSequential(value, QValueModule(spec=spec)), action_space=spec, delay_value=False)


def test_greedy_agreement_counts_the_state_automaton_pairs_where_the_network_acts_as_the_teacher():
    from torchrl_automaton.objectives import q_prior_agreement

    table = torch.rand(6, 2, 3, generator=torch.Generator().manual_seed(0))
    table[4, 1] = torch.tensor([0.5, 0.5, 0.1])  # a tie: either best action agrees
    # every state observed, some several times (the dataset's rows repeat states)
    states = torch.tensor([0, 1, 2, 3, 4, 5, 5, 5, 2])
    observation = torch.eye(6)[states]
    assert q_prior_agreement(_table_loss(table), observation, states, table) == 1.0
    student = table.clone()
    student[2, 0] = -student[2, 0]  # its greedy action flips in one of the 12 (state, ω) pairs
    assert student[2, 0].argmax() != table[2, 0].argmax()
    assert q_prior_agreement(_table_loss(student), observation, states, table) == pytest.approx(11 / 12)
    student = table.clone()
    student[4, 1] = torch.tensor([0.4, 0.6, 0.1])  # picks the other of the tied pair: still the teacher's
    assert q_prior_agreement(_table_loss(student), observation, states, table) == 1.0
