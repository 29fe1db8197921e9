"""success_probability: exact task success in surrogate ⊗ DFA."""

import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st

from torchrl_automaton.automata import DFA
from torchrl_automaton.surrogate import SurrogateEnv, TransitionModel, start_success, success_probability

ALPHABET = ("none", "a", "b")
# a then b succeeds, b first fails
TASK = DFA.from_transitions(4, ALPHABET, {(0, 1): 1, (0, 2): 3, (1, 2): 2}, accepting=[2], dead=[3])


def random_model(seed: int, S: int = 4, A: int = 3, n: int = 200, labels=(0.8, 0.1, 0.1), **kwargs) -> TransitionModel:
    g = torch.Generator().manual_seed(seed)
    return TransitionModel.from_transitions(
        states=torch.randint(0, S, (n,), generator=g), actions=torch.randint(0, A, (n,), generator=g),
        next_states=torch.randint(0, S, (n,), generator=g),
        labels=torch.multinomial(torch.tensor(labels), n, replacement=True, generator=g),
        starts=torch.randint(0, S, (5,), generator=g), num_states=S, num_actions=A, alphabet=ALPHABET, **kwargs)


def test_one_chance_per_step_is_geometric():
    # one state, one action: "a" with prob 1/4, "b" with 1/4, nothing with 1/2
    model = TransitionModel.from_transitions(
        states=torch.zeros(4, dtype=torch.long), actions=torch.zeros(4, dtype=torch.long),
        next_states=torch.zeros(4, dtype=torch.long), labels=torch.tensor([0, 0, 1, 2]),
        starts=torch.tensor([0]), num_states=1, num_actions=1, alphabet=ALPHABET)
    reach = DFA.from_transitions(2, ALPHABET, {(0, 1): 1}, accepting=[1])  # "a" anytime succeeds
    for h in (1, 2, 5):
        assert success_probability(model, reach, h)[0, 0].item() == pytest.approx(1 - 0.75 ** h)
    # TASK from ω=1 (a seen): b succeeds (1/4 per step), a and none wait
    assert success_probability(model, TASK, 3)[0, 1].item() == pytest.approx(1 - 0.75 ** 3)
    # from ω=0: success needs an a before the first b, then a b
    assert success_probability(model, TASK, 2)[0, 0].item() == pytest.approx(0.25 * 0.25)
    assert success_probability(model, TASK, 1)[0, 0].item() == 0.0


@settings(max_examples=25, deadline=None)
@given(seed=st.integers(0, 10_000), horizon=st.integers(1, 12))
def test_bounds_and_optimum(seed, horizon):
    model = random_model(seed)
    best = success_probability(model, TASK, horizon)
    policy = torch.randint(0, model.num_actions, (model.num_states, TASK.num_states),
                           generator=torch.Generator().manual_seed(seed))
    mine = success_probability(model, TASK, horizon, policy)
    assert bool(((best >= 0) & (best <= 1 + 1e-12)).all())
    assert bool((mine <= best + 1e-12).all())                                   # nobody beats the optimum
    assert bool((success_probability(model, TASK, horizon + 1) >= best - 1e-12).all())  # more time never hurts
    assert bool((success_probability(model, TASK, horizon + 1, policy) >= mine - 1e-12).all())
    # one step left: the optimum is the best single action
    constant = torch.stack([success_probability(model, TASK, 1, torch.full_like(policy, a))
                            for a in range(model.num_actions)])
    assert torch.allclose(success_probability(model, TASK, 1), constant.max(0).values)


def test_agrees_with_rolling_out_the_surrogate():
    model, horizon = random_model(3, labels=(0.5, 0.35, 0.15)), 8
    policy = torch.randint(0, model.num_actions, (model.num_states, TASK.num_states),
                           generator=torch.Generator().manual_seed(1))
    exact = float(model.start_distribution() @ success_probability(model, TASK, horizon, policy)[:, 0])
    n = 20_000
    env = SurrogateEnv(model, time_limit=horizon, batch_size=[n], seed=0)
    td = env.reset()
    omega = torch.zeros(n, dtype=torch.long)
    succeeded = torch.zeros(n, dtype=torch.bool)
    over = torch.zeros(n, dtype=torch.bool)
    for _ in range(horizon):
        td["action"] = policy[td["position"], omega]
        td = env.step(td)["next"]
        omega = TASK.step(omega, td["label"])
        succeeded |= ~over & TASK.accepting[omega]
        over |= TASK.accepting[omega] | TASK.dead[omega]
    estimate = succeeded.float().mean().item()
    assert 0.05 < exact < 0.95                         # a case where the check has teeth
    assert abs(estimate - exact) < 4 * (exact * (1 - exact) / n) ** 0.5


def test_bad_inputs():
    model = random_model(0)
    with pytest.raises(TypeError, match="model must be a TransitionModel"):
        success_probability("model", TASK, 3)
    with pytest.raises(TypeError, match="dfa must be a DFA"):
        success_probability(model, None, 3)
    with pytest.raises(ValueError, match="symbols"):
        success_probability(model, DFA.from_transitions(2, ("none", "a"), {(0, 1): 1}, accepting=[1]), 3)
    for horizon in (0, True, 2.0):
        with pytest.raises(ValueError, match="horizon must be an int >= 1"):
            success_probability(model, TASK, horizon)
    with pytest.raises(TypeError, match="policy must be a long tensor"):
        success_probability(model, TASK, 3, torch.zeros(model.num_states, TASK.num_states))
    with pytest.raises(TypeError, match="policy must be a long tensor"):
        success_probability(model, TASK, 3, torch.zeros(2, 2, dtype=torch.long))
    with pytest.raises(ValueError, match="policy actions must lie in"):
        success_probability(model, TASK, 3, torch.full((model.num_states, TASK.num_states), 3))


def _many_starts(num_starts: int = 300, seed: int = 10) -> TransitionModel:
    """Every start state reaches the goal in one step; the start counts are uneven."""
    g = torch.Generator().manual_seed(seed)
    states = torch.arange(num_starts)
    return TransitionModel.from_transitions(
        states=states, actions=torch.zeros(num_starts, dtype=torch.long),
        next_states=torch.full((num_starts,), num_starts), labels=torch.ones(num_starts, dtype=torch.long),
        starts=torch.repeat_interleave(states, torch.randint(1, 20, (num_starts,), generator=g)),
        num_states=num_starts + 1, num_actions=1, alphabet=ALPHABET)


def test_a_solving_teacher_over_many_start_states_has_success_one_not_a_rounding_above_it():
    from omegaconf import OmegaConf

    from torchrl_automaton.pipeline import stages
    from torchrl_automaton.pipeline.artifacts import Surrogate
    from torchrl_automaton.pipeline.config import Config

    model, reach = _many_starts(), DFA.from_transitions(2, ALPHABET, {(0, 1): 1}, accepting=[1])
    # What the teacher stage summed before: over these 300 starts it lands above 1.
    assert float(model.start_distribution() @ success_probability(model, reach, 3)[:, 0]) > 1.0
    assert start_success(model, reach, 3) == 1.0
    cfg = OmegaConf.merge(OmegaConf.structured(Config), {"progress": False, "teacher": {"total_frames": 256}})
    teacher = stages.teacher(cfg, Surrogate(model, 3, "student_abstracted"), reach)
    assert teacher.success == {"exact": 1.0, "optimal": 1.0}


@settings(max_examples=25, deadline=None)
@given(st.integers(0, 10_000), st.sampled_from([0.0, 0.5]), st.sampled_from(["observed", "all"]))
def test_the_sparse_and_the_dense_products_are_the_einsum_recursion(seed, alpha, support):
    # 30 transitions over 6 x 2 x 6 x 3: sparse (CSR) unless the smoothing fills the law in
    model = random_model(seed, S=6, A=2, n=30, alpha=alpha, support=support)
    joint = model.probabilities().unsqueeze(-1) * model.label_probabilities()
    successor = TASK.delta.long()
    p = torch.zeros(6, TASK.num_states, dtype=torch.float64)
    for _ in range(4):  # the definition, term by term
        after = torch.where(TASK.accepting[successor], 1.0, torch.where(TASK.dead[successor], 0.0, p[:, successor]))
        p = torch.einsum("xays,yqs->xaq", joint, after).max(1).values.clamp(0, 1)
    assert torch.allclose(success_probability(model, TASK, 4), p, atol=1e-12)
