"""success_probability: exact task success in surrogate ⊗ DFA."""

import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st

from torchrl_automaton.automata import DFA
from torchrl_automaton.surrogate import SurrogateEnv, TransitionModel, success_probability

ALPHABET = ("none", "a", "b")
# a then b succeeds, b first fails
TASK = DFA.from_transitions(4, ALPHABET, {(0, 1): 1, (0, 2): 3, (1, 2): 2}, accepting=[2], dead=[3])


def random_model(seed: int, S: int = 4, A: int = 3, n: int = 200, labels=(0.8, 0.1, 0.1)) -> TransitionModel:
    g = torch.Generator().manual_seed(seed)
    return TransitionModel.from_transitions(
        states=torch.randint(0, S, (n,), generator=g), actions=torch.randint(0, A, (n,), generator=g),
        next_states=torch.randint(0, S, (n,), generator=g),
        labels=torch.multinomial(torch.tensor(labels), n, replacement=True, generator=g),
        starts=torch.randint(0, S, (5,), generator=g), num_states=S, num_actions=A, alphabet=ALPHABET)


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
