"""The planned teacher: value iteration in surrogate ⊗ DFA against a hand-solved MDP, the Bellman
equation on random surrogates, the exact success optimum, its experience, the pipeline's
planned teacher and the warning for a teacher far from its surrogate's optimum."""

from __future__ import annotations

import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st
from train_helpers import TINY, compose, read_csv

from torchrl_automaton import pipeline
from torchrl_automaton.automata import DFA
from torchrl_automaton.data import collect_dataset
from torchrl_automaton.envs import make_env
from torchrl_automaton.objectives import planned_experience, value_iteration
from torchrl_automaton.pipeline import build_surrogate
from torchrl_automaton.surrogate import SurrogateEnv, TransitionModel, success_probability
from torchrl_automaton.trainers import (
    QLearningConfig,
    TeacherFile,
    find_automaton_transform,
    find_product_reward,
    make_agent_env,
)
from torchrl_automaton.transforms import AutomatonTransform, ProductReward

ALPHABET = ("none", "key", "door")


def corridor() -> tuple[TransitionModel, DFA]:
    """Cells 0 – 1 – 2; action 1 moves right (0→1 emits key, 1→2 emits door), action 0 goes back
    to 0. Task: key, then door; door first is fatal."""
    model = TransitionModel.from_transitions(
        states=torch.tensor([0, 0, 1, 1]), actions=torch.tensor([0, 1, 0, 1]),
        next_states=torch.tensor([0, 1, 0, 2]), labels=torch.tensor([0, 1, 0, 2]),
        starts=torch.tensor([0]), num_states=3, num_actions=2, alphabet=ALPHABET)
    dfa = DFA.from_transitions(4, ALPHABET, {(0, 1): 1, (0, 2): 3, (1, 2): 2}, accepting=[2], dead=[3])
    return model, dfa


def test_value_iteration_matches_the_hand_solved_corridor():
    model, dfa = corridor()
    reward = ProductReward(dfa, 0.9, shaping=False, step_cost=0.1)
    q = value_iteration(model, AutomatonTransform(dfa), reward, gamma=0.9, tolerance=1e-10).double()
    start, has_key = 0, int(dfa.delta[0, 1])
    # with the key, door from cell 1 accepts (+1); from cell 0 one step costs 0.1 first
    assert q[1, has_key, 1] == pytest.approx(1.0)
    assert q[0, has_key, 1] == pytest.approx(-0.1 + 0.9 * 1.0)
    assert q[0, start, 1] == pytest.approx(-0.1 + 0.9 * 1.0)            # the key moves ω to has_key
    assert q[0, start, 0] == pytest.approx(-0.1 + 0.9 * 0.8)            # waiting first
    assert q[1, start, 1] == pytest.approx(-1.0)                        # door without the key: dead
    assert q[1, start, 0] == pytest.approx(-0.1 + 0.9 * 0.8)
    greedy = q.argmax(-1)
    assert (int(greedy[0, start]), int(greedy[1, has_key]), int(greedy[1, start])) == (1, 1, 0)
    assert success_probability(model, dfa, 5, greedy)[0, 0] == pytest.approx(1.0)


@settings(max_examples=25, deadline=None)
@given(st.integers(2, 5), st.integers(1, 3), st.integers(0, 10**6), st.sampled_from([0.5, 0.9, 0.99]))
def test_value_iteration_solves_the_bellman_optimality_equation(num_states, num_actions, seed, gamma):
    generator = torch.Generator().manual_seed(seed)
    n = 40
    model = TransitionModel.from_transitions(
        states=torch.randint(num_states, (n,), generator=generator),
        actions=torch.randint(num_actions, (n,), generator=generator),
        next_states=torch.randint(num_states, (n,), generator=generator),
        labels=torch.randint(3, (n,), generator=generator), starts=torch.tensor([0]),
        num_states=num_states, num_actions=num_actions, alphabet=ALPHABET)
    _, dfa = corridor()
    automaton, product = AutomatonTransform(dfa), ProductReward(dfa, gamma, step_cost=0.02)
    q = value_iteration(model, automaton, product, gamma, tolerance=1e-9).double()
    joint = model.probabilities().unsqueeze(-1) * model.label_probabilities()          # [S, A, S', Σ]
    omega = torch.arange(dfa.num_states).unsqueeze(1).expand(-1, 3)
    reward = product.reward(omega, dfa.delta).double()                                  # r(ω, δ(ω, σ))
    keep = (~automaton.terminal_table.view(dfa.num_states, 3)).double()
    after = reward + gamma * keep * q.max(-1).values[:, dfa.delta]                      # [S', Q, Σ]
    backup = torch.einsum("xays,yqs->xqa", joint, after)
    assert torch.allclose(backup, q, atol=1e-5)  # a fixed point of the optimality operator


@pytest.mark.parametrize("source", ["teacher_env", "student_abstracted"])
def test_the_planned_policy_reaches_the_surrogates_exact_optimum(source):
    role = "teacher" if source == "teacher_env" else "student"
    data = collect_dataset("dungeon_quest", role, num_episodes=600, batch_size=300, seed=0)
    surrogate = build_surrogate("dungeon_quest", source, dataset=data, seed=0)
    model, dfa = surrogate.model, make_env("dungeon_quest").task_dfa()
    greedy = value_iteration(model, AutomatonTransform(dfa), ProductReward(dfa, 0.99, step_cost=0.01),
                             0.99).argmax(-1)
    start = model.start_distribution()
    exact = float(start @ success_probability(model, dfa, surrogate.time_limit, greedy)[:, 0])
    optimum = float(start @ success_probability(model, dfa, surrogate.time_limit)[:, 0])
    assert optimum > 0.5 and exact >= optimum - 0.01


def test_planned_experience_is_seeded_and_greedy_without_epsilon():
    model, dfa = corridor()
    cfg = QLearningConfig(baseline="no_distill", target_update="none", replay=False, batch_size=1)
    env = make_agent_env(SurrogateEnv(model, time_limit=6, batch_size=[4], seed=0), cfg, dfa)
    table = torch.zeros(3, dfa.num_states, 2)
    table[..., 1] = 1.0  # always right
    greedy = planned_experience(env, table, 40, epsilon=0.0, seed=3)
    assert greedy.shape[0] >= 40 and bool((greedy["action"] == 1).all())
    first = planned_experience(env, table, 40, epsilon=0.5, seed=3)
    again = planned_experience(env, table, 40, epsilon=0.5, seed=3)
    assert torch.equal(first["action"], again["action"]) and bool((first["action"] == 0).any())
    with pytest.raises(ValueError, match="epsilon"):
        planned_experience(env, table, 40, epsilon=1.5, seed=3)


def test_value_iteration_reads_the_product_envs_transforms():
    # the planned teacher's call: the teacher env's automaton and product reward
    model, dfa = corridor()
    cfg = QLearningConfig(baseline="no_distill", gamma=0.9)
    env = make_agent_env(SurrogateEnv(model, time_limit=6, batch_size=[2], seed=0), cfg, dfa, step_cost=0.1,
                         shaping=False)
    q = value_iteration(model, find_automaton_transform(env), find_product_reward(env), 0.9, tolerance=1e-10)
    assert q[1, int(dfa.delta[0, 1]), 1] == pytest.approx(1.0) and q[1, 0, 1] == pytest.approx(-1.0)


def test_value_iteration_refuses_bad_inputs():
    model, dfa = corridor()
    reward = ProductReward(dfa, 0.9)
    with pytest.raises(TypeError, match="ProductReward"):
        value_iteration(model, AutomatonTransform(dfa), 0.9, 0.9)
    with pytest.raises(TypeError, match="AutomatonTransform"):
        value_iteration(model, reward, reward, 0.9)
    with pytest.raises(ValueError, match="gamma"):
        value_iteration(model, AutomatonTransform(dfa), reward, 1.0)
    other = DFA(dfa.delta, dfa.accepting, dfa.dead, ("none", "door", "key"))
    with pytest.raises(ValueError, match="matched by name"):
        value_iteration(model, AutomatonTransform(other), ProductReward(other, 0.9), 0.9)
    with pytest.raises(ValueError, match="same DFA"):
        value_iteration(model, AutomatonTransform(dfa), ProductReward(DFA(dfa.delta, dfa.dead, dfa.accepting,
                                                                          ALPHABET), 0.9), 0.9)


def test_the_pipelines_planned_teacher_is_at_its_optimum_and_a_learned_one_far_below_is_warned(tmp_path):
    cfg = compose(*TINY, "stop_after=teacher")
    assert cfg.teacher_method == "planning"  # the default
    summary = pipeline.run(cfg, tmp_path / "planned")
    assert summary["teacher"]["success_exact"] >= summary["teacher"]["success_optimal"] - 0.01
    teacher = TeacherFile.load(tmp_path / "planned" / "teacher.pt")
    assert teacher.config["method"] == "planning" and int(teacher.automaton_q.counts.sum()) >= 2048
    assert [row["frames"] for row in teacher.metrics] == [0]  # planned, not learned: one greedy evaluation
    assert not (tmp_path / "planned" / "teacher_curves.png").exists()  # one evaluation makes no curve
    cfg = compose(*TINY, "stop_after=teacher", "teacher_method=qlearning")  # the paper's learned teacher
    with pytest.warns(UserWarning, match="below the surrogate's optimum"):
        summary = pipeline.run(cfg, tmp_path / "learned")
    assert summary["teacher"]["success_optimal"] - summary["teacher"]["success_exact"] > 0.01
    rows = read_csv(tmp_path / "learned" / "teacher_metrics.csv")
    assert [row["frames"] for row in rows] == [0, 512, 1024, 1536, 2048]  # a learned teacher's curve
    assert (tmp_path / "learned" / "teacher_curves.png").read_bytes()[:4] == b"\x89PNG"
