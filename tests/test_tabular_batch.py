"""The tabular agent's batched update: sequential semantics per entry, the loss's targets, annealing.

A batch is written into the table at once (``TabularQ.update_``); several rows on one entry
must leave it where applying them one at a time in batch order would, with every target taken
from the table before the batch. These tests compare against that sequential reference, and
against online Q-learning (one row per update) where the two must agree.
"""

from __future__ import annotations

import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st
from tensordict import TensorDict
from torchrl.data import Bounded, Categorical
from torchrl.modules import AdditiveGaussianModule, EGreedyModule, OrnsteinUhlenbeckProcessModule

from torchrl_automaton.envs import make_env
from torchrl_automaton.trainers import QLearningConfig, TabularQ, TrainConfig, build_agent, make_agent_env
from torchrl_automaton.trainers.algorithms.qlearning import TableAgent
from torchrl_automaton.trainers.loop import anneal

torch.set_num_threads(1)


def _sequential(table: torch.Tensor, rows: list[tuple[int, ...]], targets: list[float], alpha: float) -> torch.Tensor:
    """The reference: ``q ← q + α(y − q)`` row after row, targets fixed beforehand."""
    table = table.clone()
    for row, y in zip(rows, targets):
        table[row] = table[row] + alpha * (y - table[row])
    return table


@settings(max_examples=80, deadline=None)
@given(data=st.data(), sizes=st.lists(st.integers(1, 4), min_size=1, max_size=2), actions=st.integers(1, 3),
       alpha=st.floats(0.05, 1.0), rows=st.integers(1, 40))
def test_update_equals_rows_applied_one_at_a_time(data, sizes, actions, alpha, rows):
    # Few entries and up to 40 rows: most batches hit some entry several times.
    q = TabularQ(sizes, actions)
    generator = torch.Generator().manual_seed(data.draw(st.integers(0, 2**16)))
    with torch.no_grad():
        q.table.copy_(torch.randn(q.table.shape, generator=generator))
    before = q.table.detach().clone()
    cells = [data.draw(st.tuples(*(st.integers(0, n - 1) for n in (*sizes, actions)))) for _ in range(rows)]
    targets = data.draw(st.lists(st.floats(-5, 5), min_size=rows, max_size=rows))
    columns = [torch.tensor(c) for c in zip(*cells)]
    td_error = q.update_(columns[:-1], columns[-1], torch.tensor(targets), alpha)
    torch.testing.assert_close(q.table.detach(), _sequential(before, cells, targets, alpha), rtol=0, atol=1e-5)
    # the TD errors are those of the table before the batch
    torch.testing.assert_close(td_error, torch.tensor(targets) - before[tuple(columns)], rtol=0, atol=1e-6)


def test_update_differs_from_the_mean_of_the_updates():
    # One entry hit twice with targets 1 and 3 at α = 0.5: sequential gives 0 → 0.5 → 1.75;
    # the mean of the two updates would give 1.0, the last write 1.5.
    q = TabularQ((1,), 1)
    q.update_((torch.zeros(2, dtype=torch.long),), torch.zeros(2, dtype=torch.long), torch.tensor([1.0, 3.0]), 0.5)
    assert q.table.item() == pytest.approx(1.75)


@pytest.mark.parametrize("bad, match", [
    (lambda s, a, y: ((s, s), a, y, 0.5), "expects 1 index tensors"),
    (lambda s, a, y: ((s,), a, y[:2], 0.5), "shape"),
    (lambda s, a, y: ((s + 3,), a, y, 0.5), r"index 0 must lie in \[0, 4\)"),
    (lambda s, a, y: ((s,), a - 1, y, 0.5), r"action must lie in \[0, 2\)"),
    (lambda s, a, y: ((s,), a, y, 0.0), "alpha"),
])
def test_update_refuses_bad_input(bad, match):
    q = TabularQ((4,), 2)
    s, a, y = torch.tensor([0, 1, 2]), torch.tensor([0, 1, 0]), torch.zeros(3)
    with pytest.raises(ValueError, match=match):
        q.update_(*bad(s, a, y))


# ------------------------------------------------------------ the agent on a small MDP
# A 5-cell, 2-state product MDP inside Dungeon Quest's teacher table (25 cells × 8 states × 4
# actions): a random deterministic transition, reward and termination per (s, ω, a).
def _small_mdp(seed: int):
    g = torch.Generator().manual_seed(seed)
    shape = (5, 2, 4)
    return {"next_s": torch.randint(5, shape, generator=g), "next_w": torch.randint(2, shape, generator=g),
            "reward": torch.randn(shape, generator=g).round(decimals=2),
            "terminated": torch.rand(shape, generator=g) < 0.2}


def _batch(mdp, s, w, a):
    s, w, a = torch.tensor(s), torch.tensor(w), torch.tensor(a)
    B = len(s)
    term = mdp["terminated"][s, w, a].reshape(B, 1)
    return TensorDict({
        "position": s, "automaton_state": w, "action": a,
        "next": {"position": mdp["next_s"][s, w, a], "automaton_state": mdp["next_w"][s, w, a],
                 "reward": mdp["reward"][s, w, a].reshape(B, 1), "terminated": term, "done": term.clone(),
                 "label": torch.zeros(B, dtype=torch.long)},
    }, [B])


def _agent(cfg: TrainConfig, **kwargs) -> TableAgent:
    base = make_env("dungeon_quest", role="teacher", batch_size=[1])
    agent = build_agent(make_agent_env(base, cfg, base.task_dfa()), cfg, **kwargs)
    assert isinstance(agent, TableAgent)
    with torch.no_grad():
        agent.table.table.uniform_(-1, 1, generator=torch.Generator().manual_seed(3))
    return agent


@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 1000), rows=st.lists(st.tuples(st.integers(0, 4), st.integers(0, 1), st.integers(0, 3)),
                                                min_size=1, max_size=24))
def test_agent_batch_matches_the_sequential_reference_on_a_small_mdp(seed, rows):
    mdp = _small_mdp(seed)
    cfg = QLearningConfig(target_update="none", lr=0.5, gamma=0.9)
    batched, online = _agent(cfg), _agent(cfg)
    Q = batched.table.table.detach().clone()
    s, w, a = (list(c) for c in zip(*rows))
    batch = _batch(mdp, s, w, a)
    batched.update(batch)

    # Sequential reference, every target from the table before the batch:
    nxt = batch["next"]
    targets = (nxt["reward"].squeeze(-1) + 0.9 * (~nxt["terminated"].squeeze(-1))
               * Q[nxt["position"], nxt["automaton_state"]].max(-1).values).tolist()
    torch.testing.assert_close(batched.table.table.detach(), _sequential(Q, rows, targets, 0.5), rtol=0, atol=1e-5)

    # Online Q-learning, one row per update (each target from the table as it is then). It
    # agrees with the batch unless a row's target reads an entry an earlier row wrote.
    for i in range(len(rows)):
        online.update(batch[i:i + 1])
    reads_written = any((int(nxt["position"][j]), int(nxt["automaton_state"][j])) in {(s[i], w[i]) for i in range(j)}
                        for j in range(len(rows)))
    if not reads_written:
        torch.testing.assert_close(batched.table.table.detach(), online.table.table.detach(), rtol=0, atol=1e-5)


def test_agent_batch_with_a_hard_target_reads_the_target_copy():
    mdp = _small_mdp(0)
    cfg = QLearningConfig(target_update="hard", hard_update_period=2, lr=1.0, gamma=0.5)
    agent = _agent(cfg)
    target = agent.loss.target_value_network_params.get(agent.table_key)
    frozen = target.clone()
    assert not torch.equal(frozen, agent.table.table.detach())  # the copy is the build-time table
    batch = _batch(mdp, [0], [0], [1])
    agent.update(batch, 0)
    nxt = batch["next"]
    expected = nxt["reward"].item() + (0.0 if nxt["terminated"].item() else
                                       0.5 * frozen[nxt["position"], nxt["automaton_state"]].max().item())
    assert agent.table.table[0, 0, 1].item() == pytest.approx(expected, abs=1e-6)  # α = 1: the target itself
    agent.update(batch, 1)  # the second step reaches the period: the copy follows the table
    torch.testing.assert_close(target, agent.table.table.detach(), rtol=0, atol=0)


def test_distillation_blend_and_eta_per_batch():
    from torchrl_automaton.objectives import AutomatonQ, DistillationDQNLoss

    dfa = make_env("dungeon_quest").task_dfa()
    q_avg, counts = torch.zeros(dfa.num_states, dfa.alphabet_size), torch.zeros(dfa.num_states, dfa.alphabet_size,
                                                                                 dtype=torch.long)
    q_avg[1, 2], counts[1, 2] = 5.0, 3
    alpha, rho = 0.5, 0.5
    cfg = QLearningConfig(baseline="distill", target_update="none", lr=alpha, gamma=0.9)
    agent = _agent(cfg, loss_cls=DistillationDQNLoss, loss_kwargs={"automaton_q": AutomatonQ(q_avg, counts),
                                                                   "rho": rho})
    mdp = _small_mdp(1)
    batch = _batch(mdp, [4, 4, 0], [1, 1, 0], [2, 2, 3])
    batch["next", "label"] = torch.tensor([2, 2, 0])
    q = agent.table.table[4, 1, 2].item()
    agent.update(batch)
    # η was 0: both rows on (ω=1, σ=2) train on the pure teacher value 5, one after the other.
    assert agent.table.table[4, 1, 2].item() == pytest.approx((1 - alpha) ** 2 * q + alpha * (1 - alpha) * 5
                                                              + alpha * 5, abs=1e-5)
    eta = agent.loss.value_estimator.eta
    assert eta[1, 2].item() == 2 and eta[0, 0].item() == 1 and int(eta.sum()) == 3
    # the next batch on that pair has β = ρ² (η = 2)
    assert agent.loss.value_estimator.beta(batch[:1]).item() == pytest.approx(rho ** 2)


def test_table_agent_checkpoint_round_trip(tmp_path):
    from torchrl.data import LazyTensorStorage, TensorDictReplayBuffer

    from torchrl_automaton.trainers.checkpoint import load_checkpoint, restore_checkpoint, save_checkpoint

    cfg = QLearningConfig(target_update="hard", hard_update_period=3, lr=0.5, gamma=0.9)
    agent, fresh = _agent(cfg), _agent(cfg)
    with torch.no_grad():
        fresh.table.table.zero_()
    batch = _batch(_small_mdp(2), [0, 1, 1, 3], [0, 1, 1, 0], [0, 2, 2, 1])
    for step in range(4):
        agent.update(batch, step)
    buffer = TensorDictReplayBuffer(storage=LazyTensorStorage(8), batch_size=2)
    save_checkpoint(tmp_path / "c.pt", cfg, agent, buffer, {"frames": 4})
    assert restore_checkpoint(load_checkpoint(tmp_path / "c.pt"), cfg, fresh, buffer) == {"frames": 4}
    for key, value in agent.loss.state_dict().items():
        assert torch.equal(value, fresh.loss.state_dict()[key]), key
    assert fresh.target_updater.counter == agent.target_updater.counter
    # the table the policy reads is the restored one, and both continue alike
    assert torch.equal(fresh.table.table, agent.table.table)
    assert fresh.update(batch, 4) == agent.update(batch, 4)
    assert torch.equal(fresh.table.table, agent.table.table)


# ------------------------------------------------------------ annealing without a per-frame loop
@settings(max_examples=60, deadline=None)
@given(kind=st.sampled_from(["egreedy", "gaussian", "ou"]), end_fraction=st.floats(0.0, 1.0),
       initial=st.floats(0.01, 2.0), frames=st.integers(1, 20_000),
       calls=st.lists(st.integers(0, 3000), min_size=1, max_size=12))
def test_anneal_is_bit_identical_to_the_module_step(kind, end_fraction, initial, frames, calls):
    end = initial * end_fraction

    def make():
        if kind == "egreedy":
            return EGreedyModule(Categorical(4), eps_init=initial, eps_end=end, annealing_num_steps=frames)
        if kind == "gaussian":
            return AdditiveGaussianModule(Bounded(-1.0, 1.0, shape=(2,)), sigma_init=initial, sigma_end=end,
                                          annealing_num_steps=frames)
        return OrnsteinUhlenbeckProcessModule(Bounded(-1.0, 1.0, shape=(2,)), eps_init=initial, eps_end=end,
                                              annealing_num_steps=frames)

    stepped, annealed = make(), make()
    name = "sigma" if kind == "gaussian" else "eps"
    for n in calls:
        stepped.step(n)
        anneal(annealed, n)
        assert torch.equal(getattr(stepped, name), getattr(annealed, name)), (n, getattr(stepped, name).item(),
                                                                              getattr(annealed, name).item())


# ------------------------------------------------------------ the fused exploration policy
@pytest.mark.parametrize("eps", [0.0, 0.4, 1.0])
def test_fused_exploration_policy_writes_what_the_module_chain_writes(eps):
    from tensordict.nn import TensorDictSequential
    from torchrl.envs import ExplorationType, set_exploration_type

    from torchrl_automaton.trainers.algorithms.qlearning import TableExplorationPolicy

    cfg = QLearningConfig(target_update="none", lr=0.5, eps_init=eps, eps_end=eps)
    agent = _agent(cfg)
    with torch.no_grad():  # ties in some rows: both must break them alike
        agent.table.table.copy_(torch.randint(3, agent.table.table.shape, generator=torch.Generator().manual_seed(5)))
    assert isinstance(agent.exploration_policy, TableExplorationPolicy)
    chain = TensorDictSequential(agent.policy, agent.exploration)
    g = torch.Generator().manual_seed(0)
    td = TensorDict({"position": torch.randint(25, (64,), generator=g),
                     "automaton_state": torch.randint(8, (64,), generator=g)}, [64])
    for mode in (ExplorationType.RANDOM, ExplorationType.DETERMINISTIC):
        with set_exploration_type(mode):
            torch.manual_seed(7)
            fused = agent.exploration_policy(td.clone())
            torch.manual_seed(7)
            expected = chain(td.clone())
        assert fused.keys() == expected.keys()
        for key in expected.keys():
            assert torch.equal(fused[key], expected[key]), (mode, key)
        # and the generator is left where the chain leaves it
        torch.manual_seed(7)
        agent.exploration_policy(td.clone())
        after_fused = torch.rand(4)
        torch.manual_seed(7)
        chain(td.clone())
        assert torch.equal(after_fused, torch.rand(4)), mode
