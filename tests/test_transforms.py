"""AutomatonTransform and ProductReward: ω tracking, partial resets, labels, product reward, offline relabelling."""

from __future__ import annotations

from functools import partial

import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st
from tensordict import TensorDict
from torchrl.data import Categorical, Composite, OneHot, Unbounded
from torchrl.envs import Compose, EnvBase, SerialEnv, StepCounter, TransformedEnv
from torchrl.envs.utils import check_env_specs, step_mdp

from torchrl_automaton.automata import DFA
from torchrl_automaton.transforms import AutomatonTransform, ProductReward, potential

FAST = settings(max_examples=25, deadline=None)


class EchoEnv(EnvBase):
    """The action is the step's label, so a scripted action sequence is a scripted label
    sequence. Episodes also end on their own (``terminated``) with probability ``p_end``."""

    def __init__(self, num_symbols: int, batch_size=(), *, p_end: float = 0.0, seed: int = 0,
                 label_encoding: str = "index", reward_dtype=torch.float32, label_key: str = "label") -> None:
        super().__init__(batch_size=torch.Size(batch_size))
        shape = self.batch_size
        self.num_symbols, self.p_end = num_symbols, p_end
        self.label_encoding, self.label_key = label_encoding, label_key
        self.generator = torch.Generator().manual_seed(seed)
        self.action_spec = Categorical(num_symbols, shape=shape, dtype=torch.long)
        label = {"index": Categorical(num_symbols, shape=shape, dtype=torch.long),
                 "column": Unbounded(shape=(*shape, 1), dtype=torch.long),
                 "onehot": OneHot(num_symbols, shape=(*shape, num_symbols), dtype=torch.long),
                 "onehot_bool": OneHot(num_symbols, shape=(*shape, num_symbols), dtype=torch.bool),
                 "float": Unbounded(shape=shape, dtype=torch.float32)}[label_encoding]
        self.observation_spec = Composite({"observation": Unbounded(shape=(*shape, 1)), label_key: label}, shape=shape)
        self.reward_spec = Unbounded(shape=(*shape, 1), dtype=reward_dtype)

    def _encode(self, symbols: torch.Tensor) -> torch.Tensor:
        if self.label_encoding == "column":
            return symbols.unsqueeze(-1)
        if self.label_encoding.startswith("onehot"):
            onehot = torch.nn.functional.one_hot(symbols, self.num_symbols)
            return onehot.bool() if self.label_encoding == "onehot_bool" else onehot
        return symbols.float() if self.label_encoding == "float" else symbols

    def _reset(self, tensordict):
        shape = self.batch_size
        return TensorDict({"observation": torch.zeros(*shape, 1),
                           self.label_key: self._encode(torch.zeros(shape, dtype=torch.long)),
                           "done": torch.zeros(*shape, 1, dtype=torch.bool),
                           "terminated": torch.zeros(*shape, 1, dtype=torch.bool)}, batch_size=shape)

    def _step(self, tensordict):
        shape = self.batch_size
        action = tensordict["action"]
        ended = torch.rand(*shape, 1, generator=self.generator) < self.p_end
        return TensorDict({"observation": action.float().unsqueeze(-1), self.label_key: self._encode(action),
                           "reward": torch.full((*shape, 1), 0.25, dtype=self.reward_spec.dtype),
                           "done": ended.clone(), "terminated": ended}, batch_size=shape)

    def _set_seed(self, seed):
        self.generator.manual_seed(0 if seed is None else seed)


def quest_dfa() -> DFA:
    """a then b accepts; b first is fatal; c is a neutral side step (0 → 4 → a → 1)."""
    return DFA.from_transitions(5, ("none", "a", "b", "c"),
                                {(0, 1): 1, (0, 2): 3, (1, 2): 2, (0, 3): 4, (4, 1): 1, (4, 2): 3},
                                accepting=[2], dead=[3])


@st.composite
def dfas(draw, max_states: int = 6, max_symbols: int = 4) -> DFA:
    num_states = draw(st.integers(1, max_states))
    num_symbols = draw(st.integers(1, max_symbols))
    delta = draw(st.lists(st.lists(st.integers(0, num_states - 1), min_size=num_symbols, max_size=num_symbols),
                          min_size=num_states, max_size=num_states))
    outputs = draw(st.lists(st.integers(0, 2), min_size=num_states, max_size=num_states))
    return DFA(delta, [o == 1 for o in outputs], [o == 2 for o in outputs])


BATCH_SHAPES = [(), (3,), (2, 3)]


def product(dfa: DFA, *, onehot: bool = False, terminate: bool = True, gamma: float = 0.99, **reward) -> Compose:
    """env ⊗ DFA with the product reward: ``AutomatonTransform`` then ``ProductReward``."""
    return Compose(AutomatonTransform(dfa, onehot=onehot, terminate=terminate), ProductReward(dfa, gamma, **reward))


def scripted_rollout(env: EnvBase, symbols: torch.Tensor) -> TensorDict:
    """Roll out with the labels ``symbols [*B, T]`` (the EchoEnv's actions)."""
    return env.rollout(symbols.shape[-1], actions=list(symbols.movedim(-1, 0)), break_when_any_done=False)


# ------------------------------------------------------------------ ω tracking
@FAST
@given(dfa=dfas(), batch=st.sampled_from(BATCH_SHAPES), horizon=st.integers(1, 12), data=st.data())
def test_omega_after_scripted_labels_equals_dfa_run(dfa, batch, horizon, data):
    symbols = torch.tensor(data.draw(st.lists(st.integers(0, dfa.alphabet_size - 1),
                                              min_size=horizon * max(1, torch.Size(batch).numel()),
                                              max_size=horizon * max(1, torch.Size(batch).numel())))
                           ).reshape(*batch, horizon)
    env = TransformedEnv(EchoEnv(dfa.alphabet_size, batch), AutomatonTransform(dfa, onehot=True, terminate=False))
    rollout = scripted_rollout(env, symbols)
    trail = dfa.run(symbols, return_all=True)
    assert torch.equal(rollout["automaton_state"], trail[..., :-1])
    assert torch.equal(rollout["next", "automaton_state"], trail[..., 1:])
    assert torch.equal(rollout["next", "automaton_onehot"],
                       torch.nn.functional.one_hot(trail[..., 1:], dfa.num_states).float())


@FAST
@given(data=st.data(), batch=st.sampled_from(BATCH_SHAPES))
def test_terminal_states_end_the_episode_and_the_next_starts_at_initial(data, batch):
    dfa = quest_dfa()
    horizon = 10
    numel = max(1, torch.Size(batch).numel())
    symbols = torch.tensor(data.draw(st.lists(st.integers(0, 3), min_size=horizon * numel,
                                              max_size=horizon * numel))).reshape(*batch, horizon)
    rollout = scripted_rollout(TransformedEnv(EchoEnv(4, batch), AutomatonTransform(dfa)), symbols)
    # Expected, by hand: run the DFA, restart from 0 after an accepting or dead state.
    flat = symbols.reshape(-1, horizon).tolist()
    expected_next, expected_done = [], []
    for row in flat:
        state, states, dones = 0, [], []
        for symbol in row:
            state = int(dfa.delta[state, symbol])
            terminal = bool(dfa.accepting[state] or dfa.dead[state])
            states.append(state)
            dones.append(terminal)
            state = 0 if terminal else state
        expected_next.append(states)
        expected_done.append(dones)
    assert rollout["next", "automaton_state"].reshape(-1, horizon).tolist() == expected_next
    assert rollout["next", "done"].reshape(-1, horizon).tolist() == expected_done
    assert torch.equal(rollout["next", "terminated"], rollout["next", "done"])


def test_partial_reset_resets_only_the_done_rows():
    dfa = quest_dfa()
    for batch, mask in (((4,), torch.tensor([True, False, True, False])),
                        ((2, 3), torch.tensor([[True, False, False], [False, True, False]]))):
        env = TransformedEnv(EchoEnv(4, batch), product(dfa, onehot=True))
        td = env.reset()
        td["action"] = torch.full(batch, 1)  # "a": every row moves 0 → 1
        td = step_mdp(env.step(td))
        assert (td["automaton_state"] == 1).all()
        td["_reset"] = mask.unsqueeze(-1)
        td = env.reset(td)
        assert torch.equal(td["automaton_state"], torch.where(mask, 0, 1))
        assert torch.equal(td["automaton_onehot"].argmax(-1), td["automaton_state"])
        assert torch.equal(td["env_reward"].squeeze(-1), torch.where(mask, 0.0, 0.25))


def test_rollout_resets_rows_independently():
    # Row 0 accepts after two steps and restarts; row 1 keeps going.
    env = TransformedEnv(EchoEnv(4, (2,)), AutomatonTransform(quest_dfa()))
    rollout = scripted_rollout(env, torch.tensor([[1, 2, 1, 0], [1, 0, 0, 0]]))
    assert rollout["automaton_state"].tolist() == [[0, 1, 0, 1], [0, 1, 1, 1]]
    assert rollout["next", "automaton_state"].tolist() == [[1, 2, 1, 1], [1, 1, 1, 1]]


class NativeAutoResetEchoEnv(EchoEnv):
    """An EchoEnv that TorchRL treats as resetting its finished rows inside ``step`` (as a gymnasium
    vector env does): ``step_and_maybe_reset`` then skips ``env.reset`` and only calls the
    transforms' ``_reset_on_native_autoreset``, so nothing but the transform keeps the other rows."""

    def __init__(self, *args, **kwargs) -> None:
        super().__init__(*args, **kwargs)
        self._torchrl_native_autoreset = True


@FAST
@given(data=st.data(), batch=st.sampled_from([(3,), (2, 3)]))
def test_native_auto_reset_resets_only_the_done_rows(data, batch):
    dfa = quest_dfa()
    horizon = 8
    numel = torch.Size(batch).numel()
    symbols = torch.tensor(data.draw(st.lists(st.integers(0, 3), min_size=horizon * numel,
                                              max_size=horizon * numel))).reshape(*batch, horizon)
    make = partial(product, dfa, onehot=True)
    env = TransformedEnv(NativeAutoResetEchoEnv(4, batch), make())
    assert env.__dict__.get("_torchrl_native_autoreset")
    reference = scripted_rollout(TransformedEnv(EchoEnv(4, batch), make()), symbols)  # env.reset path
    td = env.reset()
    for t in range(horizon):
        td["action"] = symbols[..., t]
        stepped, td = env.step_and_maybe_reset(td)
        done = reference["next", "done"][..., t, 0]
        assert torch.equal(stepped["next", "done"].squeeze(-1), done)
        # the next step starts from ω = 0 in the rows that ended, from their ω' in the others
        expected = torch.where(done, 0, reference["next", "automaton_state"][..., t])
        assert torch.equal(td["automaton_state"], expected)
        assert torch.equal(td["automaton_onehot"], torch.nn.functional.one_hot(expected, dfa.num_states).float())
        assert torch.equal(td["env_reward"].squeeze(-1), torch.where(done, 0.0, 0.25))
        if t + 1 < horizon:
            assert torch.equal(td["automaton_state"], reference["automaton_state"][..., t + 1])


def test_a_skipped_row_is_not_ended_by_the_label_it_did_not_emit():
    # "a a" accepts. Both rows are at ω = 1; only row 1 steps, but the EchoEnv writes label "a" in
    # both rows: row 0's (ω, σ) = (1, a) is terminal, yet row 0 did not step.
    dfa = DFA.from_transitions(3, ("none", "a"), {(0, 1): 1, (1, 1): 2}, accepting=[2])
    env = TransformedEnv(EchoEnv(2, (2,)), product(dfa))
    td = env.reset()
    td["action"] = torch.tensor([1, 1])
    td = step_mdp(env.step(td))
    td["action"] = torch.tensor([1, 1])
    td["_step"] = torch.tensor([False, True])
    out = env.step(td)["next"]
    assert out["label"].tolist() == [1, 1]
    assert out["automaton_state"].tolist() == [1, 2]
    assert out["done"].squeeze(-1).tolist() == [False, True]
    assert out["terminated"].squeeze(-1).tolist() == [False, True]


def test_skipped_rows_of_a_partial_step_keep_their_state():
    env = TransformedEnv(EchoEnv(4, (3,)), AutomatonTransform(quest_dfa()))
    td = env.reset()
    td["action"] = torch.tensor([1, 1, 1])
    td["_step"] = torch.tensor([True, False, True])
    out = env.step(td)
    assert out["next", "automaton_state"].tolist() == [1, 0, 1]
    # The rollout mode that leaves finished rows alone uses the same mechanism. Here the
    # accepting state 2 is left by "a", so a row that kept stepping would leave it.
    dfa = DFA.from_transitions(3, ("none", "a", "b"), {(0, 1): 1, (1, 2): 2, (2, 1): 1}, accepting=[2])
    env = TransformedEnv(EchoEnv(3, (2,)), AutomatonTransform(dfa))
    rollout = env.rollout(5, actions=[torch.tensor([1, 0]), torch.tensor([2, 0])] + [torch.tensor([1, 0])] * 3,
                          break_when_any_done=False, break_when_all_done=True)
    assert rollout["next", "automaton_state"].tolist() == [[1, 2, 2, 2, 2], [0, 0, 0, 0, 0]]


def test_step_without_reset_is_a_clear_error():
    env = TransformedEnv(EchoEnv(4), AutomatonTransform(quest_dfa()))
    with pytest.raises(ValueError, match="reset the env"):
        env.step(TensorDict(action=torch.tensor(1)))


# ------------------------------------------------------------------ labels
@FAST
@given(symbols=st.lists(st.integers(0, 3), min_size=1, max_size=12),
       encoding=st.sampled_from(["onehot", "onehot_bool", "column"]))
def test_onehot_and_index_labels_give_the_same_result(symbols, encoding):
    dfa = quest_dfa()
    script = torch.tensor(symbols).expand(2, -1)
    options = {"onehot": True, "gamma": 0.9, "step_cost": 0.01}
    by_index = scripted_rollout(TransformedEnv(EchoEnv(4, (2,)), product(dfa, **options)), script)
    other = scripted_rollout(
        TransformedEnv(EchoEnv(4, (2,), label_encoding=encoding), product(dfa, **options)), script)
    for key in ("automaton_state", ("next", "automaton_state"), ("next", "automaton_onehot"),
                ("next", "reward"), ("next", "done")):
        assert torch.equal(by_index[key], other[key]), key


@pytest.mark.parametrize("bad", [4, -1, 7])
def test_label_outside_the_alphabet_raises(bad):
    # The EchoEnv emits its action as the label, so an out-of-range action is an out-of-range label.
    env = TransformedEnv(EchoEnv(4, (2,)), AutomatonTransform(quest_dfa()))
    td = env.reset()
    td["action"] = torch.tensor([0, bad])
    with pytest.raises(ValueError, match=r"alphabet \[0, 4\) \('none', 'a', 'b', 'c'\), got values in"):
        env.step(td)


def test_label_errors_name_the_problem():
    dfa = quest_dfa()
    t = AutomatonTransform(dfa)
    shape = torch.Size([2])
    with pytest.raises(TypeError, match="integer symbol index"):
        t._symbols(torch.tensor([0.0, 1.0]), shape)
    with pytest.raises(ValueError, match="not one-hot"):
        t._symbols(torch.tensor([[1, 1, 0, 0], [0, 1, 0, 0]]), shape)
    with pytest.raises(ValueError, match="not one-hot"):
        t._symbols(torch.tensor([[0.5, 0.5, 0, 0], [0, 1, 0, 0]]), shape)
    with pytest.raises(ValueError, match=r"must have shape \(2,\)"):
        t._symbols(torch.zeros(2, 3, dtype=torch.long), shape)
    with pytest.raises(ValueError, match="missing"):
        t._symbols(None, shape)
    assert t._symbols(torch.tensor([[0, 0, 1, 0], [1, 0, 0, 0]]), shape).tolist() == [2, 0]
    assert t._symbols(torch.tensor([[3], [1]], dtype=torch.int32), shape).tolist() == [3, 1]
    # With the check off, well-formed labels pass through unchanged.
    assert AutomatonTransform(dfa, check_labels=False)._symbols(torch.tensor([3, 1]), shape).tolist() == [3, 1]


def test_float_label_raises_type_error_in_a_rollout():
    env = TransformedEnv(EchoEnv(4, label_encoding="float"), AutomatonTransform(quest_dfa()))
    with pytest.raises(TypeError, match="integer"):
        env.rollout(2)


def test_label_spec_is_checked_against_the_alphabet():
    dfa = quest_dfa()
    with pytest.raises(ValueError, match="takes 8 values but the DFA alphabet has only 4"):
        TransformedEnv(EchoEnv(8), AutomatonTransform(dfa)).observation_spec  # noqa: B018
    with pytest.raises(ValueError, match="not in the env's observation spec"):
        TransformedEnv(EchoEnv(4), AutomatonTransform(dfa, label_key="symbol")).observation_spec  # noqa: B018
    # A smaller label space than Σ is fine (the DFA knows symbols the env never emits).
    check_env_specs(TransformedEnv(EchoEnv(3), AutomatonTransform(dfa)))


# ------------------------------------------------------------------ product reward
def test_potential_values():
    assert potential(quest_dfa()).tolist() == [-1.0, -0.5, 0.0, -1.0, -1.0]
    # No accepting state at all: every state is as far as it gets.
    assert potential(DFA([[0, 1], [1, 1]], [False, False], [False, True])).tolist() == [-1.0, -1.0]
    # A neutral state that can only reach a dead state is hopeless too.
    trap = DFA.from_transitions(4, 2, {(0, 1): 1, (1, 1): 2, (0, 0): 3}, accepting=[1], dead=[2])
    assert potential(trap).tolist() == [-1.0, 0.0, -1.0, -1.0]


def test_reward_values_for_accept_dead_and_shaping_steps():
    dfa = quest_dfa()
    gamma, cost = 0.9, 0.01
    phi = potential(dfa)
    env = TransformedEnv(EchoEnv(4, (3,)), product(dfa, gamma=gamma, step_cost=cost))
    # row 0: none, a, b (accept); row 1: c, b (dead); row 2: c, a, none, none
    rollout = scripted_rollout(env, torch.tensor([[0, 1, 2, 0], [3, 2, 0, 0], [3, 1, 0, 0]]))
    reward = rollout["next", "reward"].squeeze(-1)
    def shaping(w, w2):
        return gamma * phi[w2] - phi[w] - cost
    expected = torch.tensor([[shaping(0, 0), shaping(0, 1), 1.0, shaping(0, 0)],
                             [shaping(0, 4), -1.0, shaping(0, 0), shaping(0, 0)],
                             [shaping(0, 4), shaping(4, 1), shaping(1, 1), shaping(1, 1)]])
    torch.testing.assert_close(reward, expected)
    assert rollout["next", "done"].squeeze(-1).tolist() == [[False, False, True, False], [False, True, False, False],
                                                            [False] * 4]
    assert (rollout["next", "env_reward"] == 0.25).all()


def test_reward_options():
    dfa = quest_dfa()
    script = torch.tensor([[1, 0, 2], [2, 0, 0]])
    plain = TransformedEnv(EchoEnv(4, (2,)), product(
        dfa, shaping=False, accept_reward=10.0, dead_reward=-5.0, step_cost=0.5))
    reward = scripted_rollout(plain, script)["next", "reward"].squeeze(-1)
    assert reward.tolist() == [[-0.5, -0.5, 10.0], [-5.0, -0.5, -0.5]]
    # Without termination, every step that ends in an accepting/dead state pays again.
    endless = TransformedEnv(EchoEnv(4, (2,)), product(dfa, terminate=False))
    rollout = scripted_rollout(endless, script)
    torch.testing.assert_close(rollout["next", "reward"].squeeze(-1)[:, 1:], torch.tensor([[0.005, 1.0], [-1.0, -1.0]]))
    assert not rollout["next", "done"].any()


def test_reward_keeps_dtype_and_spec_is_unbounded():
    env = TransformedEnv(EchoEnv(4, (2,), reward_dtype=torch.float64),
                         product(quest_dfa()))
    check_env_specs(env)
    assert isinstance(env.reward_spec, Unbounded)
    assert env.observation_spec["env_reward"].dtype == torch.float64
    assert env.rollout(3)["next", "reward"].dtype == torch.float64


def test_gamma_one_shaping_is_telescoping():
    # With γ = 1 the shaping of an episode sums to Φ(last) − Φ(first): potential-based.
    dfa = quest_dfa()
    env = TransformedEnv(EchoEnv(4), product(dfa, gamma=1.0, terminate=False))
    rollout = scripted_rollout(env, torch.tensor([3, 0, 1, 0]))
    phi = potential(dfa)
    torch.testing.assert_close(rollout["next", "reward"].sum(), phi[1] - phi[0])


def test_shaping_scale_multiplies_the_shaping_term_only():
    dfa, gamma, cost = quest_dfa(), 0.9, 0.01
    phi = potential(dfa)
    env = TransformedEnv(EchoEnv(4, (2,)), product(dfa, gamma=gamma, step_cost=cost, shaping_scale=0.5))
    reward = scripted_rollout(env, torch.tensor([[0, 1, 2], [3, 2, 0]]))["next", "reward"].squeeze(-1)
    def shaped(w, w2):
        return 0.5 * (gamma * phi[w2] - phi[w]) - cost
    expected = [[shaped(0, 0), shaped(0, 1), 1.0], [shaped(0, 4), -1.0, shaped(0, 0)]]  # row 1 restarts after dying
    torch.testing.assert_close(reward, torch.tensor(expected))
    for bad in (0.0, -1.0):
        with pytest.raises(ValueError, match="shaping_scale must be > 0"):
            ProductReward(dfa, 0.99, shaping_scale=bad)


def loiter_rewards(reward: ProductReward) -> torch.Tensor:
    """The product reward of every non-terminal step that stays in its ω (δ(ω, σ) = ω)."""
    dfa = reward.dfa
    stays = dfa.delta == torch.arange(dfa.num_states).unsqueeze(1)
    terminal = (dfa.accepting | dfa.dead)[dfa.delta]
    return reward.symbol_table()[stays & ~terminal]


@FAST
@given(dfa=dfas(), gamma=st.floats(0.5, 0.999), scale=st.floats(0.05, 0.95))
def test_below_scale_one_loitering_always_costs_and_less_than_dying(dfa, gamma, scale):
    # step cost 1 − γ (the configs'): with k < 1 no self-loop is free, and loitering forever
    # (its reward / (1 − γ)) is still better than the dead reward −1
    loiter = loiter_rewards(ProductReward(dfa, gamma, step_cost=1 - gamma, shaping_scale=scale)).double()
    assert (loiter < -1e-6).all() and (loiter / (1 - gamma) > -1 - 1e-5).all()


def test_at_scale_one_loitering_far_from_acceptance_is_free():
    # the wandering equilibrium that shaping_scale < 1 removes: Φ(ω0) = −1, so γΦ − Φ = 1 − γ = the cost
    reward = ProductReward(quest_dfa(), 0.99, step_cost=0.01)
    assert float(loiter_rewards(reward).max()) == pytest.approx(0.0, abs=1e-7)


@settings(max_examples=40, deadline=None)
@given(dfa=dfas(), gamma=st.floats(0.5, 1.0), scale=st.floats(0.1, 2.0), cost=st.sampled_from([0.0, 0.01, 0.1]),
       data=st.data())
def test_on_random_dfas_reward_is_accept_dead_or_telescoping_shaping(dfa, gamma, scale, cost, data):
    # terminate=False: the episode runs through accepting/dead states, so every kind of step occurs
    horizon = 10
    symbols = torch.tensor(data.draw(st.lists(st.integers(0, dfa.alphabet_size - 1), min_size=horizon,
                                              max_size=horizon)))
    env = TransformedEnv(EchoEnv(dfa.alphabet_size),
                         product(dfa, terminate=False, gamma=gamma, shaping_scale=scale, step_cost=cost))
    rollout = scripted_rollout(env, symbols)
    omega, omega_next = rollout["automaton_state"], rollout["next", "automaton_state"]
    reward = rollout["next", "reward"].squeeze(-1).double()
    phi = potential(dfa).double()
    accept, dead = dfa.accepting[omega_next], dfa.dead[omega_next]
    assert (reward[accept] == 1.0).all() and (reward[dead] == -1.0).all()
    neutral = ~(accept | dead)
    shaped = scale * (gamma * phi[omega_next] - phi[omega]) - cost
    torch.testing.assert_close(reward[neutral], shaped[neutral], rtol=0, atol=1e-5)
    # up to the first accepting/dead entry the shaping telescopes: Σ γ^t (r_t + c) = k (γ^T Φ(ω_T) − Φ(ω_0))
    ends = (~neutral).nonzero()
    T = int(ends[0]) if len(ends) else horizon
    discount = gamma ** torch.arange(T, dtype=torch.float64)
    final = phi[omega_next[T - 1]] if T else phi[0]
    telescoped = scale * (gamma ** T * final - phi[0])
    assert float((discount * (reward[:T] + cost)).sum()) == pytest.approx(float(telescoped), abs=1e-4)


@FAST
@given(dfa=dfas(), batch=st.sampled_from([(3,), (2, 3)]), data=st.data())
def test_product_reward_of_stored_transitions_equals_the_online_reward(dfa, batch, data):
    # stored rows (the env's reward and ω, ω' only), shuffled as a replay sample would be
    horizon = 8
    numel = torch.Size(batch).numel()
    symbols = torch.tensor(data.draw(st.lists(st.integers(0, dfa.alphabet_size - 1), min_size=horizon * numel,
                                              max_size=horizon * numel))).reshape(*batch, horizon)
    env = TransformedEnv(EchoEnv(dfa.alphabet_size, batch, p_end=0.1), product(dfa, gamma=0.9, step_cost=0.01))
    online = scripted_rollout(env, symbols).reshape(-1)
    order = torch.randperm(online.shape[0], generator=torch.Generator().manual_seed(0))
    stored = online[order].clone()
    stored["next", "reward"] = stored["next"].pop("env_reward")
    out = ProductReward(dfa, 0.9, step_cost=0.01)(stored)
    assert torch.equal(out["next", "reward"], online[order]["next", "reward"])
    assert torch.equal(out["next", "env_reward"], online[order]["next", "env_reward"])
    # again on rows that keep their env_reward: the reward is recomputed, env_reward untouched
    again = ProductReward(dfa, 0.9, step_cost=0.01)(online.clone().exclude(("next", "reward")))
    assert torch.equal(again["next", "reward"], online["next", "reward"])


def test_symbol_table_is_the_reward_of_each_automaton_transition():
    dfa = quest_dfa()
    reward = ProductReward(dfa, 0.9, step_cost=0.01)
    table = reward.symbol_table()
    assert table.shape == (dfa.num_states, dfa.alphabet_size) and table.dtype == torch.float32
    omega = torch.arange(dfa.num_states).unsqueeze(1).expand_as(dfa.delta)
    assert torch.equal(table, reward.reward(omega, dfa.delta))
    assert table[1, 2] == 1.0 and table[0, 2] == -1.0  # a then b accepts; b first is fatal


def test_product_reward_needs_the_automaton_state_before_it():
    dfa = quest_dfa()
    with pytest.raises(ValueError, match="after an AutomatonTransform"):
        TransformedEnv(EchoEnv(4), ProductReward(dfa, 0.9)).observation_spec  # noqa: B018
    with pytest.raises(ValueError, match="after an AutomatonTransform"):
        TransformedEnv(EchoEnv(4), Compose(ProductReward(dfa, 0.9), AutomatonTransform(dfa))).observation_spec  # noqa: B018
    other = DFA.from_transitions(2, ("none", "a", "b", "c"), {(0, 1): 1}, accepting=[1])
    with pytest.raises(ValueError, match="takes 5 values but ProductReward's DFA has 2 states"):
        TransformedEnv(EchoEnv(4), Compose(AutomatonTransform(dfa), ProductReward(other, 0.9))).observation_spec  # noqa: B018


# ------------------------------------------------------------------ offline relabelling
def strip(rollout: TensorDict, keep_start: bool = False) -> TensorDict:
    """What a dataset would store without the transform's outputs (the env reward restored)."""
    data = rollout.clone()
    start = data["automaton_state"].clone()
    for key in ("automaton_state", "automaton_onehot", "env_reward"):
        data.pop(key, None)
        data["next"].pop(key, None)
    data["next", "reward"] = rollout["next", "env_reward"].clone()
    if keep_start:
        data["automaton_state"] = start
    return data


@pytest.mark.parametrize("batch", BATCH_SHAPES)
def test_offline_relabelling_equals_online(batch):
    dfa = quest_dfa()
    def make():
        return product(dfa, onehot=True, gamma=0.95, step_cost=0.01)
    env = TransformedEnv(EchoEnv(4, batch, p_end=0.1, seed=3), Compose(StepCounter(max_steps=7), make()))
    env.set_seed(3)
    torch.manual_seed(0)
    online = env.rollout(40, break_when_any_done=False)
    assert online["next", "done"].any()
    offline = make()(strip(online))
    # relabelling data collected through the transform changes nothing: its env_reward is kept
    again = make()(online.clone())
    for key in ("automaton_state", "automaton_onehot", ("next", "automaton_state"), ("next", "automaton_onehot"),
                ("next", "reward"), ("next", "env_reward"), ("next", "done"), ("next", "terminated")):
        assert torch.equal(offline[key], online[key]), key
        assert torch.equal(again[key], online[key]), key
    # A collector batch that starts mid-episode carries its first ω at the root.
    later = strip(online[..., 13:], keep_start=True)
    relabelled = make()(later)
    assert torch.equal(relabelled["next", "automaton_state"], online[..., 13:]["next", "automaton_state"])
    assert torch.equal(relabelled["next", "reward"], online[..., 13:]["next", "reward"])


def test_offline_relabelling_of_collector_batches():
    # Collector batches cut episodes anywhere; each batch carries its first ω at the root.
    from torchrl.collectors import Collector

    dfa = quest_dfa()
    def make():
        return product(dfa, onehot=True)
    env = TransformedEnv(EchoEnv(4, (3,), p_end=0.1), Compose(StepCounter(max_steps=6), make()))
    env.set_seed(0)
    torch.manual_seed(0)
    collector = Collector(env, None, frames_per_batch=30, total_frames=90)
    starts = []
    try:
        for batch in collector:
            starts.append(batch["automaton_state"][..., 0])
            relabelled = make()(strip(batch, keep_start=True))
            for key in (("next", "automaton_state"), ("next", "reward"), ("next", "done"), "automaton_state"):
                assert torch.equal(relabelled[key], batch[key]), key
    finally:
        collector.shutdown()
    assert torch.cat(starts[1:]).any()  # some batch did start mid-episode


def test_offline_relabelling_of_bare_env_data():
    # Data collected without the transform: the automaton's termination becomes an episode
    # boundary, the stored reward is kept as env_reward.
    dfa = quest_dfa()
    data = TensorDict({"next": {"label": torch.tensor([[1, 2, 1, 0, 3], [2, 2, 0, 1, 2]]),
                                "reward": torch.ones(2, 5, 1),
                                "done": torch.tensor([[False, False, False, True, False], [False] * 5]).unsqueeze(-1)}},
                      [2, 5])
    out = product(dfa, shaping=False)(data)
    assert out["automaton_state"].tolist() == [[0, 1, 0, 1, 0], [0, 0, 0, 0, 1]]
    assert out["next", "automaton_state"].tolist() == [[1, 2, 1, 1, 4], [3, 3, 0, 1, 2]]
    assert out["next", "reward"].squeeze(-1).tolist() == [[0, 1, 0, 0, 0], [-1, -1, 0, 0, 1]]
    assert (out["next", "env_reward"] == 1).all()
    assert out["next", "done"].squeeze(-1).tolist() == [[False, True, False, True, False],
                                                         [True, True, False, False, True]]


def test_offline_time_dimension_is_the_named_one():
    dfa = quest_dfa()
    labels = torch.tensor([[1, 2], [0, 1], [0, 0]])  # [T=3, N=2]: time first
    data = TensorDict({"next": {"label": labels}}, [3, 2], names=["time", None])
    out = AutomatonTransform(dfa, terminate=False)(data)
    assert out["next", "automaton_state"].tolist() == dfa.run(labels.T, return_all=True)[:, 1:].T.tolist()


def test_offline_errors():
    t = AutomatonTransform(quest_dfa())
    with pytest.raises(ValueError, match="time dimension"):
        t(TensorDict({"next": {"label": torch.tensor(1)}}, []))
    with pytest.raises(ValueError, match="'next'"):
        t(TensorDict({"label": torch.tensor([1])}, [1]))
    with pytest.raises(TypeError, match="TensorDict"):
        t({"next": {}})
    reward = ProductReward(quest_dfa(), 0.99)
    with pytest.raises(ValueError, match="env's reward"):
        reward(TensorDict({"automaton_state": torch.tensor([0]), "next": {"automaton_state": torch.tensor([1])}}, [1]))
    with pytest.raises(ValueError, match="before and after the step"):
        reward(TensorDict({"next": {"automaton_state": torch.tensor([1]), "reward": torch.zeros(1, 1)}}, [1]))
    with pytest.raises(ValueError, match="'next'"):
        reward(TensorDict({"automaton_state": torch.tensor([1])}, [1]))
    with pytest.raises(TypeError, match="TensorDict"):
        reward({"next": {}})


# ------------------------------------------------------------------ specs and batched envs
@pytest.mark.parametrize("batch", BATCH_SHAPES)
@pytest.mark.parametrize("options", [{}, {"onehot": True}, {"terminate": False}])
@pytest.mark.parametrize("with_reward", [False, True])
def test_check_env_specs(batch, options, with_reward):
    transform = product(quest_dfa(), **options) if with_reward else AutomatonTransform(quest_dfa(), **options)
    check_env_specs(TransformedEnv(EchoEnv(4, batch, p_end=0.2), transform))


def test_state_is_in_the_state_spec():
    env = TransformedEnv(EchoEnv(4, (2,)), AutomatonTransform(quest_dfa(), onehot=True))
    assert "automaton_state" in env.state_spec.keys(True)
    assert env.observation_spec["automaton_state"].space.n == 5
    assert env.observation_spec["automaton_onehot"].shape == (2, 5)


def test_serial_env_inside_and_outside():
    dfa = quest_dfa()
    def make():
        return product(dfa, onehot=True)
    script = torch.tensor([[1, 0, 2, 3], [2, 3, 1, 2]])
    reference = scripted_rollout(TransformedEnv(EchoEnv(4, (2,)), make()), script)
    inside = SerialEnv(2, lambda: TransformedEnv(EchoEnv(4), make()))
    outside = TransformedEnv(SerialEnv(2, lambda: EchoEnv(4)), make())
    for env in (inside, outside):
        check_env_specs(env)
        rollout = scripted_rollout(env, script)
        for key in (("next", "automaton_state"), ("next", "reward"), ("next", "done")):
            assert torch.equal(rollout[key], reference[key]), key
        env.close()


def product_echo_env(dfa: DFA) -> EnvBase:
    return TransformedEnv(EchoEnv(dfa.alphabet_size), product(dfa))


def test_parallel_env():
    from torchrl.envs import ParallelEnv

    env = ParallelEnv(2, partial(product_echo_env, quest_dfa()), mp_start_method="fork")
    try:
        rollout = scripted_rollout(env, torch.tensor([[1, 0, 2, 3], [2, 3, 1, 2]]))
        assert rollout["next", "automaton_state"].tolist() == [[1, 1, 2, 4], [3, 4, 1, 2]]
        torch.testing.assert_close(rollout["next", "reward"][:, 2].squeeze(-1), torch.tensor([1.0, 0.505]))
    finally:
        env.close()


def test_set_keys_and_nested_keys():
    dfa = quest_dfa()

    base = EchoEnv(4, (2,), label_key="symbol")
    transform = AutomatonTransform(dfa, onehot=True).set_keys(
        label="symbol", automaton_state=("task", "omega"), automaton_onehot=("task", "omega_onehot"))
    reward = ProductReward(dfa, 0.9, shaping=False).set_keys(automaton_state=("task", "omega"),
                                                              env_reward="true_reward")
    env = TransformedEnv(base, Compose(transform, reward))
    check_env_specs(env)
    rollout = scripted_rollout(env, torch.tensor([[1, 2], [2, 0]]))
    assert rollout["next", "task", "omega"].tolist() == [[1, 2], [3, 0]]
    assert rollout["next", "reward"].squeeze(-1).tolist() == [[0.0, 1.0], [-1.0, 0.0]]
    assert "true_reward" in rollout["next"].keys(True) and "env_reward" not in rollout["next"].keys(True)
    assert ("task", "omega") in env.state_spec.keys(True)
    reward.set_keys(env_reward=None)
    assert reward.tensor_keys.env_reward == "env_reward"
    with pytest.raises(ValueError, match="not a key of AutomatonTransform"):
        transform.set_keys(observation="obs")
    with pytest.raises(ValueError, match="not a key of ProductReward"):
        reward.set_keys(label="symbol")
    with pytest.raises(TypeError, match="str or a tuple"):
        transform.set_keys(label=3)
    with pytest.raises(TypeError, match="str or a tuple"):
        reward.set_keys(reward=3)


def test_constructor_errors():
    with pytest.raises(TypeError, match="DFA"):
        AutomatonTransform("not a dfa")
    with pytest.raises(TypeError, match="DFA"):
        ProductReward("not a dfa", 0.9)
    with pytest.raises(ValueError, match="gamma"):
        ProductReward(quest_dfa(), 1.5)
    with pytest.raises(TypeError, match="step_cost"):
        ProductReward(quest_dfa(), 0.9, step_cost="0.1")
    with pytest.raises(TypeError, match="gamma"):
        ProductReward(quest_dfa(), True)
    # the reward options are ProductReward's, not the automaton transform's
    with pytest.raises(TypeError, match="step_cost"):
        AutomatonTransform(quest_dfa(), step_cost=0.1)


def test_device_move_refreshes_the_tables():
    t = AutomatonTransform(quest_dfa()).to("cpu")
    assert t._tables[0] is t.next_state_table
    assert "AutomatonTransform(states=5" in repr(t)
    assert "ProductReward(states=5, accept=1.0, dead=-1.0, shaping=True" in repr(ProductReward(quest_dfa(), 0.9))


@pytest.mark.parametrize("name", ["step_cost", "accept_reward", "dead_reward", "gamma"])
@pytest.mark.parametrize("value", [float("nan"), float("inf")])
def test_non_finite_reward_coefficients_are_refused(name, value):
    dfa = DFA.from_transitions(2, ("none", "goal"), {(0, 1): 1}, accepting=[1])
    with pytest.raises(ValueError, match=f"{name} must be finite"):
        ProductReward(dfa, **({"gamma": 0.9} | {name: value}))
