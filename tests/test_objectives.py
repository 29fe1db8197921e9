"""AutomatonQ, DistillationEstimator and the distillation losses (DQN, DDPG, TD3)."""

from __future__ import annotations

import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st
from tensordict import TensorDict
from tensordict.nn import TensorDictModule
from torchrl.data import Bounded, Categorical, LazyTensorStorage, TensorDictReplayBuffer
from torchrl.modules import QValueActor, ValueOperator
from torchrl.objectives import DDPGLoss, DQNLoss, TD3Loss, ValueEstimators
from torchrl.objectives.value import TD0Estimator

from torchrl_automaton.objectives import (
    AutomatonQ,
    DistillationDDPGLoss,
    DistillationDQNLoss,
    DistillationEstimator,
    DistillationTD3Loss,
    init_table_from_automaton_q,
)

torch.set_num_threads(1)
# TorchRL warns that no target updater is attached; these tests never update targets.
pytestmark = pytest.mark.filterwarnings("ignore:No target network updater")

NUM_STATES, ALPHABET, OBS, ACTIONS = 3, 4, 5, 4
TABLE_KEYS = ("q_avg", "teacher_counts", "eta", "rho")


# ---------------------------------------------------------------- fixtures
def make_batch(omega, sigma, *, action=None, continuous=False, seed=0) -> TensorDict:
    omega, sigma = torch.as_tensor(omega), torch.as_tensor(sigma)
    n = omega.shape[0]
    g = torch.Generator().manual_seed(seed)
    if action is None:
        action = torch.rand(n, 2, generator=g) * 2 - 1 if continuous else torch.randint(ACTIONS, (n,), generator=g)
    return TensorDict(
        {
            "observation": torch.randn(n, OBS if not continuous else 2, generator=g),
            "action": action,
            "automaton_state": omega,
            "next": {
                "observation": torch.randn(n, OBS if not continuous else 2, generator=g),
                "reward": torch.randn(n, 1, generator=g),
                "done": torch.zeros(n, 1, dtype=torch.bool),
                "terminated": torch.tensor([[i % 3 == 2] for i in range(n)]),
                "label": sigma,
                "automaton_state": omega,
            },
        },
        batch_size=[n],
    )


def teacher_table(seen_pairs: dict[tuple[int, int], tuple[float, int]]) -> AutomatonQ:
    q = torch.zeros(NUM_STATES, ALPHABET)
    n = torch.zeros(NUM_STATES, ALPHABET, dtype=torch.long)
    for (w, s), (value, count) in seen_pairs.items():
        q[w, s], n[w, s] = value, count
    return AutomatonQ(q, n)


def q_net(seed=0) -> QValueActor:
    torch.manual_seed(seed)
    module = torch.nn.Sequential(torch.nn.Linear(OBS, 8), torch.nn.Tanh(), torch.nn.Linear(8, ACTIONS))
    return QValueActor(module, in_keys=["observation"], spec=Categorical(ACTIONS))


class Critic(torch.nn.Module):
    def __init__(self):
        super().__init__()
        self.net = torch.nn.Sequential(torch.nn.Linear(4, 8), torch.nn.Tanh(), torch.nn.Linear(8, 1))

    def forward(self, obs, act):
        return self.net(torch.cat([obs, act], -1))


def actor_critic(seed=0):
    torch.manual_seed(seed)
    actor = TensorDictModule(
        torch.nn.Sequential(torch.nn.Linear(2, 2), torch.nn.Tanh()), in_keys=["observation"], out_keys=["action"]
    )
    critic = ValueOperator(Critic(), in_keys=["observation", "action"])
    return actor, critic


SPEC = Bounded(-1.0, 1.0, shape=(2,))


def build(kind: str, automaton_q: AutomatonQ | None, rho: float = 0.5):
    """A (plain or distillation) loss of ``kind`` on freshly seeded, identical networks."""
    if kind == "dqn":
        net = q_net()
        if automaton_q is None:
            loss = DQNLoss(net, action_space=Categorical(ACTIONS))
        else:
            loss = DistillationDQNLoss(net, automaton_q, rho, action_space=Categorical(ACTIONS))
    elif kind == "ddpg":
        actor, critic = actor_critic()
        loss = DDPGLoss(actor, critic) if automaton_q is None else DistillationDDPGLoss(actor, critic, automaton_q, rho)
    else:
        actor, critic = actor_critic()
        if automaton_q is None:
            loss = TD3Loss(actor, critic, action_spec=SPEC)
        else:
            loss = DistillationTD3Loss(actor, critic, automaton_q, rho, action_spec=SPEC)
    loss.make_value_estimator(gamma=0.9)
    return loss


def run(loss, batch):
    """Loss values and parameter gradients of one forward/backward (TD3's noise seeded)."""
    loss.zero_grad(set_to_none=True)
    torch.manual_seed(123)
    out = loss(batch.clone())
    total = sum(v for k, v in out.items() if k.startswith("loss"))
    total.backward()
    grads = {name: p.grad.clone() for name, p in loss.named_parameters() if p.grad is not None}
    return out, grads


def capture_targets(loss) -> list[torch.Tensor]:
    """Record what the loss's value estimator returns (the TD target the loss regresses on)."""
    captured: list[torch.Tensor] = []
    estimator = loss.value_estimator
    original = estimator.value_estimate

    def spy(*args, **kwargs):
        captured.append(original(*args, **kwargs))
        return captured[-1]

    estimator.value_estimate = spy
    return captured


KINDS = ["dqn", "ddpg", "td3"]


# ---------------------------------------------------------------- AutomatonQ
def test_from_experience_on_replay_buffer_matches_hand_computation():
    omega = torch.tensor([0, 0, 1, 2, 0, 1, 1, 0])
    sigma = torch.tensor([1, 1, 0, 3, 2, 0, 0, 1])
    data = make_batch(omega, sigma, seed=3)
    rb = TensorDictReplayBuffer(storage=LazyTensorStorage(20))
    rb.extend(data)
    teacher = q_net(seed=7)
    with torch.no_grad():
        action_value = teacher.module[0](data["observation"])  # the raw net, so nothing is overwritten
    taken = action_value[torch.arange(8), data["action"]].double()
    expected_sum = torch.zeros(NUM_STATES, ALPHABET, dtype=torch.float64)
    expected_n = torch.zeros(NUM_STATES, ALPHABET, dtype=torch.long)
    for i in range(8):
        expected_sum[omega[i], sigma[i]] += taken[i]
        expected_n[omega[i], sigma[i]] += 1
    expected = torch.where(expected_n > 0, expected_sum / expected_n.clamp_min(1), 0.0).float()

    aq = AutomatonQ.from_experience(rb[:], teacher, NUM_STATES, ALPHABET, chunk_size=3)
    assert torch.equal(aq.counts, expected_n)
    torch.testing.assert_close(aq.q_avg, expected, rtol=0, atol=1e-6)
    # The greedy action a QValueActor writes must not replace the action taken.
    assert not torch.equal(action_value.argmax(-1), data["action"])


def test_from_experience_callable_critic_onehot_and_mask():
    omega, sigma = torch.tensor([0, 1, 1, 2]), torch.tensor([1, 2, 2, 3])
    data = make_batch(omega, sigma)
    data["action"] = torch.nn.functional.one_hot(data["action"], ACTIONS)
    data["valid"] = torch.tensor([True, True, False, True])
    aq = AutomatonQ.from_experience(
        data, lambda td: td["next", "reward"].squeeze(-1) * 0 + 2.0, NUM_STATES, ALPHABET, mask_key="valid"
    )
    assert aq.counts[1, 2] == 1 and aq.counts.sum() == 3
    assert aq.q_avg[2, 3] == 2.0
    # one-hot actions are decoded for a QValueActor teacher
    teacher = q_net(seed=1)
    aq2 = AutomatonQ.from_experience(data, teacher, NUM_STATES, ALPHABET)
    with torch.no_grad():
        av = teacher.module[0](data["observation"])
    assert torch.isclose(aq2.q_avg[0, 1], av[0].dot(data["action"][0].float()))
    # a state-action critic (TD3/DDPG teacher) is read at the action in the data
    _, critic = actor_critic()
    cont = make_batch(omega, sigma, continuous=True)
    aq3 = AutomatonQ.from_experience(cont, critic, NUM_STATES, ALPHABET)
    with torch.no_grad():
        expected = critic.module(cont["observation"], cont["action"])[0, 0]
    assert torch.isclose(aq3.q_avg[0, 1], expected)


@settings(max_examples=40, deadline=None)
@given(
    st.lists(
        st.tuples(st.integers(0, NUM_STATES - 1), st.integers(0, ALPHABET - 1), st.floats(-10, 10)),
        min_size=1,
        max_size=40,
    ),
    st.integers(1, 40),
)
def test_q_avg_is_per_pair_mean_and_streaming_is_order_free(samples, split):
    omega = torch.tensor([s[0] for s in samples])
    sigma = torch.tensor([s[1] for s in samples])
    values = torch.tensor([s[2] for s in samples], dtype=torch.float32)
    batch = TensorDict({"automaton_state": omega, ("next", "label"): sigma}, batch_size=[len(samples)])
    aq = AutomatonQ.zeros(NUM_STATES, ALPHABET)
    aq.update(batch[:split], values[:split])
    aq.update(batch[split:], values[split:])
    for w in range(NUM_STATES):
        for s in range(ALPHABET):
            pair = [v for (a, b, v) in samples if (a, b) == (w, s)]
            assert aq.counts[w, s] == len(pair)
            if pair:
                mean = sum(float(torch.tensor(v, dtype=torch.float32)) for v in pair) / len(pair)
                assert abs(float(aq.q_avg[w, s]) - mean) <= 1e-4 * (1 + abs(mean))
            else:
                assert aq.q_avg[w, s] == 0.0


def test_save_load_roundtrip_and_table(tmp_path):
    aq = teacher_table({(0, 1): (1.25, 3), (2, 3): (-0.5, 1)})
    aq.alphabet = ("none", "key", "chest", "dragon")
    path = tmp_path / "sub" / "automaton_q.pt"
    aq.save(path)
    back = AutomatonQ.load(path)
    assert torch.equal(back.q_avg, aq.q_avg) and torch.equal(back.counts, aq.counts)
    assert back.alphabet == aq.alphabet
    text = back.to_table()
    assert "dragon" in text and "1.250 (3)" in text and "—" in text
    assert "σ2" not in back.to_table(("a", "b", "c", "σ3"))
    assert not list(path.parent.glob(".*.tmp"))


def test_load_rejects_corrupt_and_foreign_files(tmp_path):
    bad = tmp_path / "bad.pt"
    bad.write_bytes(b"not a torch file")
    with pytest.raises(ValueError, match="bad.pt"):
        AutomatonQ.load(bad)
    state = teacher_table({(0, 1): (1.0, 2)}).state_dict()
    for field, value, match in [
        ("counts", torch.zeros(2, 2, dtype=torch.long), "counts"),
        ("version", 99, "version"),
        ("format", "other", "format"),
        ("q_avg", "x", "q_avg"),
    ]:
        broken = dict(state, **{field: value})
        torch.save(broken, tmp_path / "f.pt")
        with pytest.raises(ValueError, match=match):
            AutomatonQ.load(tmp_path / "f.pt")


def test_automaton_q_bad_inputs():
    q, n = torch.zeros(2, 3), torch.zeros(2, 3, dtype=torch.long)
    with pytest.raises(ValueError, match="counts"):
        AutomatonQ(q, torch.zeros(3, 2, dtype=torch.long))
    with pytest.raises(TypeError, match="q_avg"):
        AutomatonQ(torch.zeros(2, 3, dtype=torch.long), n)
    with pytest.raises(TypeError, match="counts"):
        AutomatonQ(q, torch.zeros(2, 3))
    with pytest.raises(ValueError, match="counts"):
        AutomatonQ(q, n - 1)
    with pytest.raises(ValueError, match="q_avg"):
        AutomatonQ(q + 1, n)  # a value for pairs never seen
    with pytest.raises(ValueError, match="q_avg"):
        AutomatonQ(torch.full((2, 3), float("nan")), n + 1)
    aq = AutomatonQ(q, n)
    batch = TensorDict({"automaton_state": torch.tensor([0, 2]), ("next", "label"): torch.tensor([0, 1])}, [2])
    with pytest.raises(ValueError, match="automaton_state"):
        aq.update(batch, torch.zeros(2))
    batch["automaton_state"] = torch.tensor([0.0, 1.0])
    with pytest.raises(TypeError, match="automaton_state"):
        aq.update(batch, torch.zeros(2))
    batch["automaton_state"] = torch.tensor([0, 1])
    with pytest.raises(ValueError, match="values"):
        aq.update(batch, torch.zeros(3))
    with pytest.raises(TypeError, match="values"):
        aq.update(batch, torch.zeros(2, dtype=torch.long))


# ---------------------------------------------------------------- distillation
@pytest.mark.parametrize("kind", KINDS)
def test_beta_zero_for_pairs_the_teacher_never_saw_is_identical_to_torchrl(kind):
    # The teacher saw (0, 1) and (1, 2); the batch holds only other pairs.
    aq = teacher_table({(0, 1): (5.0, 3), (1, 2): (-2.0, 1)})
    batch = make_batch([0, 1, 2, 0, 2, 1], [0, 0, 3, 2, 1, 3], continuous=kind != "dqn")
    out_plain, grads_plain = run(build(kind, None), batch)
    out_dist, grads_dist = run(build(kind, aq, rho=0.5), batch)
    for key in out_plain.keys():  # noqa: SIM118 (iterating a TensorDict walks its batch dim)
        assert torch.equal(out_plain[key], out_dist[key]), key
    assert grads_plain.keys() == grads_dist.keys() and grads_plain
    for name in grads_plain:
        assert torch.equal(grads_plain[name], grads_dist[name]), name


@pytest.mark.parametrize("kind", KINDS)
def test_rho_zero_after_one_visit_is_identical_to_torchrl(kind):
    aq = teacher_table({(0, 1): (5.0, 3), (2, 3): (-2.0, 1)})
    batch = make_batch([0, 2, 0, 1], [1, 3, 1, 0], continuous=kind != "dqn")
    distill = build(kind, aq, rho=0.0)
    first = capture_targets(distill)
    run(distill, batch)  # η = 0 here: 0 ** 0 = 1, the teacher value is used once
    assert first[0].reshape(-1)[[0, 1, 2]].tolist() == [5.0, -2.0, 5.0]
    out_dist, grads_dist = run(distill, batch)
    out_plain, grads_plain = run(build(kind, None), batch)
    for key in out_plain.keys():  # noqa: SIM118 (iterating a TensorDict walks its batch dim)
        assert torch.equal(out_plain[key], out_dist[key]), key
    for name in grads_plain:
        assert torch.equal(grads_plain[name], grads_dist[name]), name


@pytest.mark.parametrize("kind", KINDS)
def test_beta_one_target_is_exactly_q_avg_and_gradients_reach_only_the_student(kind):
    aq = teacher_table({(0, 1): (0.75, 3), (1, 2): (-1.5, 2), (2, 0): (3.0, 1)})
    batch = make_batch([0, 1, 2, 0, 1], [1, 2, 0, 1, 2], continuous=kind != "dqn")
    loss = build(kind, aq, rho=1.0)
    targets = capture_targets(loss)
    for _ in range(3):  # ρ = 1: β stays 1 however often the pairs are trained on
        targets.clear()
        out, grads = run(loss, batch)
        expected = torch.tensor([0.75, -1.5, 3.0, 0.75, -1.5])
        assert len(targets) == 1
        assert torch.equal(targets[0].reshape(-1), expected)
        if kind != "dqn":
            assert torch.equal(out["target_value"], expected)
    assert any(g.abs().sum() > 0 for g in grads.values())
    estimator = loss.value_estimator
    for name in TABLE_KEYS:
        buffer = getattr(estimator, name)
        assert not buffer.requires_grad and buffer.grad is None
    assert not targets[0].requires_grad
    if kind == "dqn":  # the regression is then on Q_avg itself
        net = loss.value_network
        with loss.value_network_params.to_module(net):
            pred = net(batch.clone())["action_value"].gather(-1, batch["action"].unsqueeze(-1)).squeeze(-1)
        torch.testing.assert_close(out["loss"], (pred - expected).pow(2).mean())


@pytest.mark.parametrize("kind", KINDS)
def test_eta_counts_exactly_the_sampled_multiset(kind):
    aq = teacher_table({(0, 1): (1.0, 1)})
    omega, sigma = [0, 0, 1, 2, 0, 1, 0], [1, 1, 3, 0, 2, 3, 1]
    batch = make_batch(omega, sigma, continuous=kind != "dqn")
    loss = build(kind, aq, rho=0.5)
    expected = torch.zeros(NUM_STATES, ALPHABET, dtype=torch.long)
    for w, s in zip(omega, sigma):
        expected[w, s] += 1
    run(loss, batch)
    assert torch.equal(loss.value_estimator.eta, expected)
    run(loss, batch)
    assert torch.equal(loss.value_estimator.eta, 2 * expected)
    # (0, 1) was trained on 3 times per batch: β = 0.5 ** 6; 0 for pairs the teacher never saw
    beta = loss.value_estimator.beta(batch)
    assert beta.tolist() == [0.5**6, 0.5**6, 0.0, 0.0, 0.0, 0.0, 0.5**6]
    loss.eval()
    run(loss, batch)
    assert torch.equal(loss.value_estimator.eta, 2 * expected)


def test_blend_is_partial_between_extremes():
    aq = teacher_table({(0, 1): (4.0, 2)})
    loss = build("ddpg", aq, rho=0.5)
    batch = make_batch([0, 0], [1, 1], continuous=True)
    plain_target = run(build("ddpg", None), batch)[0]["target_value"]
    run(loss, batch)  # η: 0 → 2
    out = run(loss, batch)[0]  # β = 0.25
    torch.testing.assert_close(out["target_value"], 0.25 * 4.0 + 0.75 * plain_target)


@pytest.mark.parametrize("kind", KINDS)
def test_state_dict_holds_the_tables_and_restores_eta(kind):
    aq = teacher_table({(0, 1): (1.0, 4)})
    loss = build(kind, aq, rho=0.3)
    batch = make_batch([0, 0, 1], [1, 1, 2], continuous=kind != "dqn")
    run(loss, batch)
    state = loss.state_dict()
    for name in TABLE_KEYS:
        assert f"_value_estimator.{name}" in state
    fresh = build(kind, teacher_table({}), rho=0.9)
    fresh.load_state_dict(state)
    assert torch.equal(fresh.value_estimator.eta, loss.value_estimator.eta)
    assert torch.equal(fresh.value_estimator.q_avg, aq.q_avg)
    assert float(fresh.value_estimator.rho) == pytest.approx(0.3)
    assert torch.equal(fresh.value_estimator.automaton_q.counts, aq.counts)


def test_make_value_estimator_rewraps_and_keeps_eta():
    aq = teacher_table({(0, 1): (1.0, 4)})
    loss = DistillationDQNLoss(q_net(), aq, 0.5, action_space=Categorical(ACTIONS))
    assert isinstance(loss.value_estimator, DistillationEstimator)
    run(loss, make_batch([0, 0], [1, 1]))
    loss.make_value_estimator(gamma=0.5)
    estimator = loss.value_estimator
    assert isinstance(estimator, DistillationEstimator) and isinstance(estimator.base, TD0Estimator)
    assert float(estimator.base.gamma) == 0.5 and estimator.eta[0, 1] == 2
    loss.make_value_estimator(ValueEstimators.TD1, gamma=0.7)
    assert isinstance(loss.value_estimator, DistillationEstimator) and loss.value_estimator.eta[0, 1] == 2
    custom = TD0Estimator(gamma=0.2, value_network=loss.value_network)
    loss.make_value_estimator(custom)
    assert loss.value_estimator.base is custom
    # a ready-made DistillationEstimator is installed as is
    own = DistillationEstimator(TD0Estimator(gamma=0.1, value_network=None), aq, 1.0)
    loss.make_value_estimator(own)
    assert loss.value_estimator is own
    # keys set on the loss reach the wrapped estimator; ω and σ are loss inputs
    loss.set_keys(reward="r")
    assert loss.value_estimator.tensor_keys.reward == "r"
    assert "automaton_state" in loss.in_keys and ("next", "label") in loss.in_keys


def test_estimator_forward_and_custom_keys():
    aq = teacher_table({(1, 2): (7.0, 1)})
    value_net = TensorDictModule(torch.nn.Linear(OBS, 1), in_keys=["observation"], out_keys=["state_value"])
    est = DistillationEstimator(
        TD0Estimator(gamma=0.9, value_network=value_net), aq, 1.0, automaton_state_key="omega", label_key="sigma"
    )
    batch = make_batch([1, 0], [2, 2])
    batch["omega"], batch["sigma"] = batch["automaton_state"], batch["next", "label"].unsqueeze(-1)
    out = est(batch.clone())
    assert out["value_target"][0, 0] == 7.0
    torch.testing.assert_close(out["advantage"][0, 0], 7.0 - out["state_value"][0, 0])
    assert "omega" in est.in_keys and "sigma" in est.in_keys
    assert est.eta[1, 2] == 1 and est.eta[0, 2] == 1


def test_distillation_bad_inputs():
    aq = teacher_table({(0, 1): (1.0, 1)})
    base = TD0Estimator(gamma=0.9, value_network=None)
    for rho in (1.5, -0.1, float("nan")):
        with pytest.raises(ValueError, match="rho"):
            DistillationEstimator(base, aq, rho)
        with pytest.raises(ValueError, match="rho"):
            DistillationDQNLoss(q_net(), aq, rho, action_space=Categorical(ACTIONS))
    for rho in ("0.5", True, None):
        with pytest.raises(TypeError, match="rho"):
            DistillationEstimator(base, aq, rho)
    with pytest.raises(TypeError, match="automaton_q"):
        DistillationDQNLoss(q_net(), {"q": 1}, 0.5, action_space=Categorical(ACTIONS))
    with pytest.raises(TypeError, match="base"):
        DistillationEstimator(torch.nn.Linear(1, 1), aq, 0.5)
    loss = build("dqn", aq)
    with pytest.raises(ValueError, match="automaton_state"):
        run(loss, make_batch([0, NUM_STATES], [1, 1]))
    bad_label = make_batch([0, 1], [1, 1])
    bad_label["next", "label"] = torch.tensor([1.0, 1.0])
    with pytest.raises(TypeError, match="label"):
        run(loss, bad_label)
    with pytest.raises(ValueError, match="label"):
        run(loss, make_batch([0, 1], [1, ALPHABET]))


def test_init_table_from_automaton_q():
    aq = teacher_table({(0, 1): (1.0, 1), (0, 2): (4.0, 3), (2, 0): (-1.0, 2)})
    table = torch.full((5, NUM_STATES, ACTIONS), 9.0)
    init_table_from_automaton_q(table, aq, reduce="mean")
    assert torch.equal(table[:, 0], torch.full((5, ACTIONS), 3.25))
    assert torch.equal(table[:, 1], torch.full((5, ACTIONS), 9.0))  # never seen: untouched
    assert torch.equal(table[:, 2], torch.full((5, ACTIONS), -1.0))
    init_table_from_automaton_q(table, aq, reduce="max")
    assert torch.equal(table[:, 0], torch.full((5, ACTIONS), 4.0))
    with pytest.raises(ValueError, match="reduce"):
        init_table_from_automaton_q(table, aq, reduce="min")
    module = torch.nn.Module()
    module.table = torch.nn.Parameter(torch.zeros(2, NUM_STATES, ACTIONS))
    init_table_from_automaton_q(module, aq)
    assert module.table[1, 0, 3] == 3.25 and module.table.requires_grad
    with pytest.raises(ValueError, match="table"):
        init_table_from_automaton_q(torch.zeros(5, 2, ACTIONS), aq)


@settings(max_examples=30, deadline=None)
@given(
    st.lists(st.tuples(st.integers(0, NUM_STATES - 1), st.integers(0, ALPHABET - 1)), min_size=1, max_size=20),
    st.lists(st.integers(0, 3), min_size=NUM_STATES * ALPHABET, max_size=NUM_STATES * ALPHABET),
    st.floats(0.0, 1.0),
    st.integers(1, 3),
)
def test_blend_matches_the_formula_and_eta_accumulates(pairs, teacher_n, rho, repeats):
    counts = torch.tensor(teacher_n).reshape(NUM_STATES, ALPHABET)
    q_avg = torch.where(counts > 0, torch.arange(counts.numel()).reshape(counts.shape).float() - 5, 0.0)
    est = DistillationEstimator(TD0Estimator(gamma=0.9, value_network=None), AutomatonQ(q_avg, counts), rho)
    omega = torch.tensor([p[0] for p in pairs])
    sigma = torch.tensor([p[1] for p in pairs])
    td = TensorDict({"automaton_state": omega, ("next", "label"): sigma}, batch_size=[len(pairs)])
    target = torch.linspace(-1, 1, len(pairs)).unsqueeze(-1)
    multiset = torch.zeros_like(counts)
    for w, s in pairs:
        multiset[w, s] += 1
    for k in range(repeats):
        eta_before = k * multiset[omega, sigma]
        beta = torch.where(counts[omega, sigma] > 0, torch.tensor(rho, dtype=torch.float64) ** eta_before, 0.0)
        beta = beta.float().unsqueeze(-1)
        expected = beta * q_avg[omega, sigma].unsqueeze(-1) + (1 - beta) * target
        out = est.blend(td, target)
        assert torch.equal(out, expected)
        assert bool(((beta >= 0) & (beta <= 1)).all())
        assert torch.equal(est.eta, (k + 1) * multiset)


def test_min_teacher_count_is_passed_through_the_loss():
    aq = teacher_table({(0, 1): (5.0, 2), (1, 1): (3.0, 3)})
    loss = DistillationDQNLoss(q_net(), aq, 1.0, min_teacher_count=3, action_space=Categorical(ACTIONS))
    assert loss.value_estimator.beta(make_batch([0, 1], [1, 1])).tolist() == [0.0, 1.0]
    with pytest.raises(ValueError, match="min_teacher_count"):
        DistillationDQNLoss(q_net(), aq, 1.0, min_teacher_count=0, action_space=Categorical(ACTIONS))
