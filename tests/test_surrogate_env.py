"""SurrogateEnv sampling, specs, time limit; build_surrogate's two sources; kernel fidelity."""

from __future__ import annotations

import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st
from torchrl.envs import Compose, TransformedEnv
from torchrl.envs.utils import check_env_specs

from torchrl_automaton.data import BehaviourConfig, collect_dataset
from torchrl_automaton.envs import make_env
from torchrl_automaton.pipeline import build_surrogate
from torchrl_automaton.surrogate import (
    GridCoarsening,
    SurrogateEnv,
    TransitionModel,
    cumulative_table,
    kernel_fidelity,
    true_abstract_kernel,
)
from torchrl_automaton.transforms import AutomatonTransform, ProductReward


@pytest.fixture(scope="module")
def student_data():
    return collect_dataset("dungeon_quest", num_episodes=400, batch_size=400, seed=0)


@pytest.fixture(scope="module")
def coarse_model(student_data):
    return TransitionModel.from_dataset(student_data, GridCoarsening((10, 10), 2))


def _step_from(env, position, action):
    td = env.reset()
    td["position"], td["action"] = position, action
    return env.step(td)["next"]


@pytest.mark.parametrize("role", ["teacher", "student"])
def test_alpha_zero_reproduces_a_deterministic_env_exactly(role):
    data = collect_dataset("dungeon_quest", role, num_episodes=300, batch_size=300, seed=1)
    model = TransitionModel.from_dataset(data, alpha=0.0)
    real = make_env("dungeon_quest", role)
    nxt, lab = real.transition_table(), real.label_table()
    s, a = model.visited.nonzero(as_tuple=True)
    assert len(s) > 0.8 * 4 * len(real.layout.reachable())
    p = model.probabilities()[s, a]
    assert torch.equal(p.argmax(-1), nxt[s, a]) and bool((p.max(-1).values == 1.0).all())
    env = SurrogateEnv(model, time_limit=10, batch_size=[len(s)], seed=0)
    for _ in range(5):
        out = _step_from(env, s, a)
        assert torch.equal(out["position"], nxt[s, a])
        assert torch.equal(out["label"], lab[s, a])


def test_sampling_frequencies_match_the_model_at_batch_4096(coarse_model):
    model = coarse_model.with_smoothing(alpha=0.5, support="observed")
    p, lp = model.probabilities(), model.label_probabilities()
    # the four visited pairs with the most spread-out rows, and the four most likely to emit events
    visited = model.visited.nonzero()
    rows_p = p[visited[:, 0], visited[:, 1]]
    spread = (rows_p > 0).sum(-1)
    events = (rows_p * (1 - lp[visited[:, 0], visited[:, 1], :, 0])).sum(-1)
    chosen = spread.argsort(descending=True)[:4].tolist()
    chosen += [i for i in events.argsort(descending=True).tolist() if i not in chosen][:4]
    pairs = visited[chosen]
    batch, steps = 4096, 20
    rows = torch.arange(batch) % len(pairs)
    env = SurrogateEnv(model, time_limit=100, batch_size=[batch], seed=123)
    next_counts = torch.zeros(len(pairs), model.num_states)
    joint = torch.zeros(len(pairs), model.num_states, len(model.alphabet))
    for _ in range(steps):
        out = _step_from(env, pairs[rows, 0], pairs[rows, 1])
        next_counts.index_put_((rows, out["position"]), torch.ones(batch), accumulate=True)
        joint.index_put_((rows, out["position"], out["label"]), torch.ones(batch), accumulate=True)
    n = batch * steps / len(pairs)
    expected = p[pairs[:, 0], pairs[:, 1]]
    freq = next_counts / n
    sigma = (expected * (1 - expected) / n).sqrt()
    assert bool(((freq - expected).abs() <= 5 * sigma + 1e-12).all())
    assert bool((next_counts[expected == 0] == 0).all())
    expected_joint = expected.unsqueeze(-1) * lp[pairs[:, 0], pairs[:, 1]]
    sigma = (expected_joint * (1 - expected_joint) / n).sqrt()
    assert bool(((joint / n - expected_joint).abs() <= 5 * sigma + 1e-12).all())
    assert float(joint[:, :, 1:].sum()) > 100  # events were drawn, not only "none"


def test_next_state_and_label_are_drawn_independently_given_the_transition():
    # From (0, 0) the data went to 1 and to 2 twice each, and each of those emitted "a" once and "b"
    # once: s' and σ are independent fair coins, so each of the four (s', σ) has probability 1/4.
    # Drawing σ with the uniform that chose s' would only ever give (1, a) and (2, b).
    model = TransitionModel.from_transitions(
        states=torch.tensor([0, 0, 0, 0]), actions=torch.tensor([0, 0, 0, 0]),
        next_states=torch.tensor([1, 1, 2, 2]), labels=torch.tensor([1, 2, 1, 2]),
        starts=torch.tensor([0]), num_states=3, num_actions=1, alphabet=("none", "a", "b"))
    assert model.label_probabilities()[0, 0, 1:, 1:].tolist() == [[0.5, 0.5], [0.5, 0.5]]
    batch = 4096
    env = SurrogateEnv(model, time_limit=10, batch_size=[batch], seed=0)
    out = _step_from(env, torch.zeros(batch, dtype=torch.long), torch.zeros(batch, dtype=torch.long))
    joint = torch.zeros(3, 3)
    joint.index_put_((out["position"], out["label"]), torch.ones(batch), accumulate=True)
    assert joint[0].sum() == 0 and joint[:, 0].sum() == 0
    sigma = (0.25 * 0.75 / batch) ** 0.5
    assert bool(((joint[1:, 1:] / batch - 0.25).abs() <= 5 * sigma).all()), joint


def test_resets_follow_the_start_distribution():
    data = collect(make_env("dungeon_quest", "teacher", batch_size=[64], random_start=True), 500)
    model = TransitionModel.from_dataset(data)
    env = SurrogateEnv(model, time_limit=5, batch_size=[4096], seed=0)
    counts = torch.zeros(model.num_states)
    for _ in range(10):
        counts += torch.bincount(env.reset()["position"], minlength=model.num_states)
    expected, n = model.start_distribution(), counts.sum()
    sigma = (expected * (1 - expected) / n).sqrt()
    assert bool(((counts / n - expected).abs() <= 5 * sigma + 1e-12).all())
    assert bool((counts[expected == 0] == 0).all())


def collect(env, num):
    from torchrl_automaton.data import collect as _collect

    return _collect(env, num, seed=0)


def test_check_env_specs_alone_and_in_the_product(coarse_model, student_data):
    env = SurrogateEnv(coarse_model, time_limit=30, batch_size=[6], seed=0)
    check_env_specs(env)
    dfa = make_env("dungeon_quest").task_dfa()
    check_env_specs(TransformedEnv(env, Compose(AutomatonTransform(dfa, onehot=True), ProductReward(dfa, 0.99))))
    check_env_specs(SurrogateEnv(coarse_model, time_limit=3, batch_size=[2, 3], seed=0))


def test_observation_is_the_teacher_map_feature_scheme(coarse_model):
    env = SurrogateEnv(coarse_model, time_limit=30, batch_size=[25], seed=0)
    teacher = make_env("dungeon_quest", "teacher")
    cells = torch.arange(25)
    assert torch.equal(env.observe(cells), teacher.dynamics.observe(cells))
    td = env.rollout(5, break_when_any_done=False)
    assert torch.equal(td["next", "observation"], env.observe(td["next", "position"]))


def test_time_limit_truncates_and_nothing_else_terminates(coarse_model):
    env = SurrogateEnv(coarse_model, time_limit=7, batch_size=[16], seed=0)
    td = env.rollout(21, break_when_any_done=False)
    truncated = td["next", "truncated"].squeeze(-1)
    assert bool(truncated[:, [6, 13, 20]].all()) and int(truncated.sum()) == 16 * 3
    assert not bool(td["next", "terminated"].any())
    assert td["next", "elapsed_steps"][0].tolist() == [1, 2, 3, 4, 5, 6, 7] * 3
    assert not bool(td["next", "reward"].any())


def test_automaton_transform_terminates_surrogate_episodes(student_data):
    model = TransitionModel.from_dataset(collect_dataset("dungeon_quest", "teacher", num_episodes=300, seed=0))
    dfa = make_env("dungeon_quest").task_dfa()
    env = TransformedEnv(SurrogateEnv(model, time_limit=50, batch_size=[256], seed=0),
                         AutomatonTransform(dfa))
    torch.manual_seed(0)
    td = env.rollout(50, break_when_any_done=False)
    omega = td["next", "automaton_state"]
    terminal = dfa.accepting[omega] | dfa.dead[omega]
    assert torch.equal(td["next", "terminated"].squeeze(-1), terminal)
    assert bool(dfa.dead[omega].any())  # the surrogate does reach the dragon


def test_same_seed_same_rollout(coarse_model):
    actions = torch.randint(4, (40, 32), generator=torch.Generator().manual_seed(0))

    def run(seed):
        env = SurrogateEnv(coarse_model, time_limit=15, batch_size=[32], seed=seed)
        td, out = env.reset(), []
        for t in range(40):
            td["action"] = actions[t]
            step, td = env.step_and_maybe_reset(td)
            out.append(step["next", "position"])
        return torch.stack(out)

    assert torch.equal(run(4), run(4))
    assert not torch.equal(run(4), run(5))


def test_bad_actions_and_arguments_raise(coarse_model):
    env = SurrogateEnv(coarse_model, time_limit=5, batch_size=[2], seed=0)
    td = env.reset()
    with pytest.raises(TypeError, match="integer index"):
        env.step(td.set("action", torch.zeros(2)))
    with pytest.raises(ValueError, match=r"must lie in \[0, 3\]"):
        env.step(td.set("action", torch.tensor([0, 4])))
    with pytest.raises(ValueError, match="one index per env"):
        env.step(td.set("action", torch.zeros(2, 1, dtype=torch.long)))
    with pytest.raises(ValueError, match="time_limit must be >= 1"):
        SurrogateEnv(coarse_model, time_limit=0)
    with pytest.raises(TypeError, match="model must be a TransitionModel"):
        SurrogateEnv("counts", time_limit=5)


@settings(max_examples=50)
@given(st.lists(st.sampled_from([0.0, 0.0, 1e-9, 0.3, 1.0, 5.0]), min_size=1, max_size=12),
       st.lists(st.floats(0.0, 1.0 - 2 ** -24), min_size=1, max_size=20))
def test_inverse_cdf_never_draws_a_zero_mass_index(weights, draws):
    p = torch.tensor(weights, dtype=torch.float64)
    if float(p.sum()) == 0:
        p[0] = 1.0
    cdf = cumulative_table(p / p.sum())
    index = (cdf.unsqueeze(0) <= torch.tensor(draws, dtype=torch.float32).unsqueeze(1)).sum(-1)
    assert bool((index < len(weights)).all()) and bool((p[index] > 0).all())


# ---------------------------------------------------------------------- build_surrogate


def test_student_abstracted_dungeon_quest_is_the_paper_5x5(student_data):
    env = build_surrogate("dungeon_quest", "student_abstracted", dataset=student_data, batch_size=[4])
    assert env.grid_shape == (5, 5) and env.num_states == 25 and env.time_limit == 150
    assert env.model.info["source"] == "student_abstracted"
    assert env.model.state_abstraction() == GridCoarsening((10, 10), 2)
    check_env_specs(env)


def test_teacher_env_source_uses_the_teacher_map(tmp_path):
    data = collect_dataset("dungeon_quest", "teacher", num_episodes=100, batch_size=100, path=tmp_path / "d")
    env = build_surrogate("dungeon_quest", "teacher_env", dataset=str(tmp_path / "d"))
    assert env.grid_shape == (5, 5) and env.time_limit == 50
    assert torch.equal(env.model.counts, TransitionModel.from_dataset(data).counts)


def test_continuous_student_is_discretized_with_prototype_actions():
    env = build_surrogate("dungeon_quest_continuous", num_episodes=60, batch_size=[3], seed=0)
    assert env.grid_shape == (5, 5) and env.model.num_actions == 4 and env.time_limit == 200
    assert env.model.action_abstraction().size == 4
    check_env_specs(env)
    teacher = build_surrogate("dungeon_quest_continuous", "teacher_env", num_episodes=30)
    assert teacher.grid_shape == (5, 5)


@pytest.mark.parametrize("name", ["blind_craftsman", "officeworld", "building_bridge"])
def test_every_grid_domain_builds_from_both_sources(name):
    student = build_surrogate(name, "student_abstracted", num_episodes=30, batch_size=[2])
    teacher = build_surrogate(name, "teacher_env", num_episodes=30, batch_size=[2])
    real = make_env(name, "teacher")
    assert teacher.grid_shape == real.grid_shape
    h, w = make_env(name).grid_shape
    assert student.grid_shape == (-(-h // 2), -(-w // 2))
    check_env_specs(student)


def test_build_surrogate_rejects_mismatched_data(student_data):
    with pytest.raises(ValueError, match="needs data from the teacher env"):
        build_surrogate("dungeon_quest", "teacher_env", dataset=student_data)
    with pytest.raises(ValueError, match="alphabet"):
        build_surrogate("officeworld", "student_abstracted", dataset=student_data)
    with pytest.raises(ValueError, match="source must be one of"):
        build_surrogate("dungeon_quest", "teacher", dataset=student_data)
    with pytest.raises(TypeError, match="dataset must be"):
        build_surrogate("dungeon_quest", dataset=[1, 2])


# ---------------------------------------------------------------------- fidelity


def test_fidelity_improves_with_dataset_size():
    real = make_env("dungeon_quest")
    kernel, defined = true_abstract_kernel(real)
    reports = []
    for n in (20, 800):
        data = collect_dataset("dungeon_quest", num_episodes=n, batch_size=n, seed=0,
                               behaviour=BehaviourConfig(explorer_fraction=0.0))
        model = TransitionModel.from_dataset(data, alpha=1.0, support="observed")
        reports.append((kernel_fidelity(model, kernel, defined), kernel_fidelity(model.with_smoothing(alpha=0.0),
                                                                                 kernel, defined)))
    (small, small_exact), (big, big_exact) = reports
    assert small_exact.tv_max == big_exact.tv_max == 0.0
    assert big.unvisited_fraction < small.unvisited_fraction
    assert 0 < big.tv_mean < small.tv_mean
    assert small.pairs == big.pairs == 4 * len(real.layout.reachable())


def test_coarse_true_kernel_is_a_distribution_on_defined_states():
    real = make_env("dungeon_quest")
    kernel, defined = true_abstract_kernel(real, GridCoarsening((10, 10), 2))
    assert torch.allclose(kernel[defined].sum(-1), torch.ones(int(defined.sum()), 4, dtype=torch.float64))
    assert bool(defined.all())
    with pytest.raises(TypeError, match="GridEnv"):
        true_abstract_kernel(make_env("dungeon_quest_continuous"))
