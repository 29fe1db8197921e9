"""The transfer modes (DESIGN.md, "Transfer modes"): the lifted start, potential-based advice,
and advice under CRM."""

from __future__ import annotations

import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st
from tensordict import TensorDict
from torchrl.envs import Compose, TransformedEnv
from torchrl.envs.utils import check_env_specs

from torchrl_automaton.envs import make_env
from torchrl_automaton.objectives import lift_teacher_table, teacher_state_values
from torchrl_automaton.surrogate import GridCoarsening
from torchrl_automaton.trainers import (
    QLearningConfig,
    build_agent,
    counterfactual_transitions,
    find_automaton_transform,
    make_agent_env,
    train,
)
from torchrl_automaton.trainers.baselines import reward_transforms_after
from torchrl_automaton.transforms import AutomatonTransform, PotentialAdvice, ProductReward


def advised_env(batch_size: int = 4, seed: int = 0, potential: torch.Tensor | None = None, role: str = "student"):
    """Dungeon Quest ⊗ DFA ⊗ advice; the 5×5 teacher map (φ_s the identity) ends episodes often."""
    base = make_env("dungeon_quest", role=role, batch_size=[batch_size], seed=seed)
    dfa = base.task_dfa()
    phi = GridCoarsening((10, 10), 2) if role == "student" else GridCoarsening((5, 5), 1)
    if potential is None:
        potential = torch.rand(phi.size, dfa.num_states, generator=torch.Generator().manual_seed(seed))
    automaton, reward = AutomatonTransform(dfa), ProductReward(dfa, 0.99, step_cost=0.01)
    return TransformedEnv(base, Compose(automaton, reward, PotentialAdvice(potential, 0.99, phi))), potential, phi


# ---------------------------------------------------------------- the lifted start
@pytest.mark.parametrize("grid, factor", [((10, 10), 2), ((9, 12), 2), ((12, 12), 3)])
def test_the_lifted_table_is_the_teachers_through_phi_entry_by_entry(grid, factor):
    phi = GridCoarsening(grid, factor)
    teacher = torch.randn(phi.size, 5, 4, generator=torch.Generator().manual_seed(1))
    student = lift_teacher_table(torch.zeros(grid[0] * grid[1], 5, 4), teacher, phi)
    for s in range(grid[0] * grid[1]):
        r, c = divmod(s, grid[1])
        cell = (r // factor) * phi.grid_shape[1] + c // factor
        assert torch.equal(student[s], teacher[cell]), s


def test_lifting_into_the_trainers_table_agent_changes_its_greedy_policy():
    base = make_env("dungeon_quest", role="student", batch_size=[2])
    cfg = QLearningConfig(baseline="no_distill", replay=False, batch_size=1, target_update="none",
                      num_envs=2, eval_episodes=2)
    env = make_agent_env(base, cfg, base.task_dfa())
    agent = build_agent(env, cfg)
    phi = GridCoarsening((10, 10), 2)
    teacher = torch.randn(phi.size, 8, 4, generator=torch.Generator().manual_seed(0))
    lift_teacher_table(agent.policy[0].module, teacher, phi)
    td = env.reset()
    chosen = agent.policy(td)["action"]
    expected = teacher[phi(td["position"]), td["automaton_state"]].argmax(-1)
    assert torch.equal(chosen.argmax(-1) if chosen.ndim > 1 else chosen, expected)


@pytest.mark.parametrize("teacher, message", [
    (torch.zeros(25, 7, 4), "must agree on automaton states and actions"),
    (torch.zeros(25, 8), "teacher_table must be a float tensor"),
    (torch.zeros(4, 8, 4), "outside the teacher's 4 states"),
])
def test_a_teacher_that_does_not_fit_is_refused(teacher, message):
    with pytest.raises((TypeError, ValueError), match=message):
        lift_teacher_table(torch.zeros(100, 8, 4), teacher, GridCoarsening((10, 10), 2))


# ---------------------------------------------------------------- potential-based advice
def test_advice_env_passes_check_env_specs():
    env, _, _ = advised_env()
    check_env_specs(env)


def test_advice_adds_gamma_phi_next_minus_phi_and_zero_after_termination():
    env, potential, phi = advised_env(batch_size=8, role="teacher")
    plain = TransformedEnv(make_env("dungeon_quest", role="teacher", batch_size=[8], seed=0),
                           Compose(AutomatonTransform(env.base_env.task_dfa()),
                                   ProductReward(env.base_env.task_dfa(), 0.99, step_cost=0.01)))
    torch.manual_seed(3)
    rollout = env.rollout(120, break_when_any_done=False)
    torch.manual_seed(3)
    reference = plain.rollout(120, break_when_any_done=False)
    assert torch.equal(rollout["action"], reference["action"])
    nxt = rollout["next"]
    before = potential[phi(rollout["position"]), rollout["automaton_state"]]
    after = potential[phi(nxt["position"]), nxt["automaton_state"]]
    terminated = nxt["terminated"].squeeze(-1)
    assert bool(terminated.any()), "the rollout should contain terminations to test"
    after = torch.where(terminated, 0.0, after)
    advice = nxt["reward"].squeeze(-1) - reference["next", "reward"].squeeze(-1)
    torch.testing.assert_close(advice, 0.99 * after - before)


@settings(max_examples=25, deadline=None)
@given(seed=st.integers(0, 2**16), gamma=st.floats(0.5, 1.0))
def test_the_discounted_advice_of_an_episode_telescopes(seed, gamma):
    """Σ_t γ^t F_t = γ^T·Φ(s_T)·[not terminated] − Φ(s_0) for every episode (Ng et al. 1999)."""
    generator = torch.Generator().manual_seed(seed)
    S, Q, T = 6, 3, 12
    potential = torch.randn(S, Q, generator=generator, dtype=torch.float64)
    states = torch.randint(S, (T + 1,), generator=generator)
    omegas = torch.randint(Q, (T + 1,), generator=generator)
    terminated = torch.zeros(T, 1, dtype=torch.bool)
    terminated[-1] = bool(torch.rand(1, generator=generator) < 0.5)
    steps = TensorDict({"position": states[:-1], "automaton_state": omegas[:-1], "next": {
        "position": states[1:], "automaton_state": omegas[1:], "reward": torch.zeros(T, 1, dtype=torch.float64),
        "terminated": terminated}}, [T])
    PotentialAdvice(potential, gamma).forward(steps)
    discounted = (steps["next", "reward"].squeeze(-1) * gamma ** torch.arange(T, dtype=torch.float64)).sum()
    tail = 0.0 if bool(terminated[-1]) else gamma ** T * float(potential[states[-1], omegas[-1]])
    assert float(discounted) == pytest.approx(tail - float(potential[states[0], omegas[0]]), abs=1e-9)


def _optimal_q(P: torch.Tensor, R: torch.Tensor, terminal: torch.Tensor, gamma: float) -> torch.Tensor:
    """Value iteration of a small MDP: ``P[s, a, s']``, ``R[s, a, s']``, ``terminal[s']``."""
    q = torch.zeros(P.shape[:2], dtype=torch.float64)
    for _ in range(2000):
        v = torch.where(terminal, 0.0, q.max(-1).values)
        q = (P * (R + gamma * v)).sum(-1)
    return q


@settings(max_examples=30, deadline=None)
@given(seed=st.integers(0, 2**16))
def test_advice_leaves_the_optimal_policy_of_a_small_mdp_unchanged(seed):
    """The advice the transform computes, on every transition of a random 5-state MDP with one
    absorbing goal: Q*_advised(s, a) = Q*(s, a) − Φ(s), so the greedy actions are the same."""
    generator = torch.Generator().manual_seed(seed)
    S, A, gamma = 5, 3, 0.9
    P = torch.rand(S, A, S, generator=generator, dtype=torch.float64) ** 4
    P /= P.sum(-1, keepdim=True)
    R = torch.randn(S, A, S, generator=generator, dtype=torch.float64)
    terminal = torch.zeros(S, dtype=torch.bool)
    terminal[S - 1] = True
    potential = torch.randn(S, 1, generator=generator, dtype=torch.float64) * 3
    s, a, s2 = torch.meshgrid(torch.arange(S), torch.arange(A), torch.arange(S), indexing="ij")
    n = S * A * S
    steps = TensorDict({"position": s.reshape(-1), "automaton_state": torch.zeros(n, dtype=torch.long), "next": {
        "position": s2.reshape(-1), "automaton_state": torch.zeros(n, dtype=torch.long),
        "reward": R.reshape(n, 1).clone(), "terminated": terminal[s2.reshape(-1)].unsqueeze(-1)}}, [n])
    PotentialAdvice(potential, gamma).forward(steps)
    advised = steps["next", "reward"].reshape(S, A, S)
    q, q_advised = _optimal_q(P, R, terminal, gamma), _optimal_q(P, advised, terminal, gamma)
    torch.testing.assert_close(q_advised[:-1], q[:-1] - potential[:-1], rtol=0, atol=1e-8)
    gaps = q.sort(-1, descending=True).values
    clear = (gaps[:, 0] - gaps[:, 1] > 1e-6)[:-1]  # states whose best action is unique
    assert torch.equal(q_advised[:-1].argmax(-1)[clear], q[:-1].argmax(-1)[clear])


@pytest.mark.parametrize("potential, message", [
    (torch.zeros(25), "potential must be a float tensor"),
    (torch.zeros(25, 8, dtype=torch.long), "potential must be a float tensor"),
    (torch.full((25, 8), float("nan")), "potential must be finite"),
])
def test_a_bad_potential_is_refused(potential, message):
    with pytest.raises((TypeError, ValueError), match=message):
        PotentialAdvice(potential, 0.99)


def test_positions_outside_the_potential_are_refused():
    advice = PotentialAdvice(torch.zeros(10, 8), 0.99, GridCoarsening((10, 10), 2))  # φ_s: 25 cells, Φ: 10
    steps = TensorDict({"position": torch.tensor([0, 99]), "automaton_state": torch.zeros(2, dtype=torch.long),
                        "next": {"position": torch.tensor([1, 98]), "automaton_state": torch.zeros(2, dtype=torch.long),
                                 "reward": torch.zeros(2, 1)}}, [2])
    message = r"abstract states must lie in \[0, 10\) \(the potential.s rows\), got \[0, 24\]"
    with pytest.raises(ValueError, match=message):
        advice.forward(steps)


# ---------------------------------------------------------------- advice under CRM
def test_crm_recomputes_the_advice_of_every_counterfactual_row():
    env, potential, phi = advised_env(batch_size=8, seed=2, role="teacher")
    automaton = find_automaton_transform(env)
    torch.manual_seed(0)
    batch = env.rollout(60, break_when_any_done=False).reshape(-1)
    reward_transforms = reward_transforms_after(env, automaton)
    assert [type(t) for t in reward_transforms] == [ProductReward, PotentialAdvice]
    rows = counterfactual_transitions(batch, automaton, reward_transforms)
    B, Q, S = batch.shape[0], automaton.num_states, automaton.num_symbols
    omega = rows["automaton_state"]
    sigma = batch["next", "label"].repeat(Q)
    omega_next = automaton.next_state_table[omega * S + sigma]
    term = rows["next", "terminated"].squeeze(-1)
    position, position_next = batch["position"].repeat(Q), batch["next", "position"].repeat(Q)
    product = reward_transforms[0].symbol_table()[omega, sigma]
    advice = 0.99 * torch.where(term, 0.0, potential[phi(position_next), omega_next]) - potential[phi(position), omega]
    torch.testing.assert_close(rows["next", "reward"].squeeze(-1), product + advice)
    # the real rows are unchanged
    real = torch.arange(B) + batch["automaton_state"] * B
    torch.testing.assert_close(rows["next", "reward"][real], batch["next", "reward"])


def test_the_crm_loop_stores_advised_counterfactual_rows():
    cfg = QLearningConfig(baseline="crm", replay=False, batch_size=1, target_update="none",
                      num_envs=4, frames_per_batch=64, total_frames=64, eval_every=64, eval_episodes=2,
                      buffer_size=64, progress=False)
    base = make_env("dungeon_quest", batch_size=[4], seed=0)
    phi = GridCoarsening((10, 10), 2)
    potential = torch.rand(phi.size, base.task_dfa().num_states, generator=torch.Generator().manual_seed(5))

    def env_fn(batch_size, seed):
        return make_agent_env(make_env("dungeon_quest", batch_size=[batch_size], seed=seed), cfg, base.task_dfa(),
                              advice=PotentialAdvice(potential, cfg.gamma, phi), step_cost=0.01)

    stored = train(env_fn, cfg).replay_buffer[:]
    table = ProductReward(base.task_dfa(), 0.99, step_cost=0.01).symbol_table()
    omega, sigma = stored["automaton_state"], stored["next", "label"]
    term = stored["next", "terminated"].squeeze(-1)
    after = torch.where(term, 0.0, potential[phi(stored["next", "position"]), stored["next", "automaton_state"]])
    expected = table[omega, sigma] + 0.99 * after - potential[phi(stored["position"]), omega]
    torch.testing.assert_close(stored["next", "reward"].squeeze(-1), expected)


def test_teacher_values_as_the_potential():
    table = torch.randn(25, 8, 4)
    env, _, _ = advised_env(potential=teacher_state_values(table))
    assert torch.equal(env.transform[-1].potential, table.max(-1).values)
