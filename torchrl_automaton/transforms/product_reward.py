"""The product reward of env ⊗ DFA (paper Eq. 4) as a TorchRL reward transform.

The reward of a step is a function of the automaton states before and after it, ``r(ω, ω')``,
tabulated ``[Q, Q]`` at construction: one gather per step, and the same function serves online
steps, stored transitions and CRM's counterfactual rows.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import torch
from tensordict import TensorDictBase
from tensordict.utils import NestedKey
from torchrl.data import Categorical, Composite, Unbounded
from torchrl.envs.transforms import Transform

from torchrl_automaton.automata import DFA
from torchrl_automaton.transforms.automaton import _as_batch, _like, _reset_key
from torchrl_automaton.transforms.keys import renamed_keys, specs_changed

__all__ = ["ProductReward", "potential"]


def potential(dfa: DFA) -> torch.Tensor:
    """Shaping potential ``Φ(ω) = −dist(ω, F) / max_dist`` of every state, float ``[Q]``.

    ``dist`` is :meth:`DFA.distance_to_accept` and ``max_dist`` its largest finite value (at
    least 1). A state from which no accepting state is reachable (dead states, and neutral
    states that can only lead to dead ones) gets ``Φ = −1``, the potential of the farthest
    state that can still succeed, so that shaping never rewards moving into a hopeless state.

    Example:
        >>> from torchrl_automaton.automata import DFA
        >>> dfa = DFA.from_transitions(4, ("none", "a", "b"), {(0, 1): 1, (0, 2): 3, (1, 2): 2},
        ...                            accepting=[2], dead=[3])
        >>> potential(dfa).tolist()
        [-1.0, -0.5, 0.0, -1.0]
    """
    dist = dfa.distance_to_accept()
    reachable = dist >= 0
    max_dist = max(int(dist.max()), 1) if bool(reachable.any()) else 1
    # + 0.0 turns the accepting states' -0.0 into 0.0.
    return torch.where(reachable, -dist.float() / max_dist + 0.0, torch.tensor(-1.0))


class ProductReward(Transform):
    """Replace the reward by the product reward ``r(ω, ω')`` of paper Eq. 4.

    Place it after an :class:`~torchrl_automaton.transforms.AutomatonTransform`: it reads the
    automaton state before the step (the root ``automaton_state`` of the step's input, which the
    automaton transform carries from the previous step) and after it (``("next",
    "automaton_state")``). For a step ω → ω':

    * ``accept_reward`` (+1) if ω' is accepting, ``dead_reward`` (−1) if ω' is dead;
    * otherwise ``k·(gamma·Φ(ω') − Φ(ω))`` (with ``shaping``, see
      :func:`potential`; ``k`` is ``shaping_scale``) ``− step_cost``.

    A step that stays in ω earns ``k·(1 − gamma)·|Φ(ω)| − step_cost``. At ``k = 1`` and
    ``step_cost = 1 − gamma`` that is exactly 0 in the states farthest from acceptance (``Φ = −1``):
    loitering there is free, a flat value is a Bellman fixed point, and a learner can settle on
    wandering. With ``step_cost = 1 − gamma`` and ``0 < k < 1`` every step that stays in ω costs
    between ``(1 − k)(1 − gamma)`` and ``1 − gamma``: loitering always costs, and loitering
    forever (value above ``−1``) stays better than entering a dead state (``dead_reward = −1``).

    The environment's own reward is moved to ``"env_reward"`` (an observation entry, 0 after a
    reset, so that evaluation can read the true task reward) and ``"reward"`` holds the product
    reward; a transition that already holds ``("next", "env_reward")`` (one collected through this
    transform) keeps it. The reward spec becomes :class:`~torchrl.data.Unbounded` (the product
    reward leaves the env's range) with the env's shape and dtype. Termination is the
    automaton transform's business (with its ``terminate=False`` every step that *ends* in an
    accepting (dead) state earns ``accept_reward`` (``dead_reward``)). A row that a partial step
    skips keeps ω' = ω and gets the reward of staying.

    Stored transitions: :meth:`forward` on a tensordict holding root ``automaton_state`` and
    ``("next", "automaton_state")`` (any batch shape, e.g. a replay sample or a trajectory
    relabelled by the automaton transform's own ``forward``) writes the reward the online
    transform writes for those transitions.

    Keys are set with keyword arguments or :meth:`set_keys` (``automaton_state``, ``reward``,
    ``env_reward``).

    Args:
        dfa: the task automaton (the one the automaton transform tracks).
        gamma: discount of the shaping term ``gamma·Φ(ω') − Φ(ω)``; use the agent's γ.

    Keyword Args:
        accept_reward, dead_reward: reward for entering an accepting / a dead state.
        shaping: add potential-based shaping on non-terminal steps.
        shaping_scale: ``k``, the factor of the shaping term (a potential ``k·Φ``), > 0.
        step_cost: subtracted on every step that enters neither an accepting nor a dead state.

    Example:
        >>> import torch
        >>> from torchrl.envs import GymEnv, TransformedEnv, Compose
        >>> from torchrl_automaton.automata import DFA
        >>> from torchrl_automaton.transforms import AutomatonTransform, LabelingTransform, ProductReward
        >>> # FrozenLake 4x4: reach the goal (cell 15) after visiting the top-right cell 3.
        >>> symbol_of_cell = torch.zeros(16, dtype=torch.long)
        >>> symbol_of_cell[3], symbol_of_cell[15] = 1, 2
        >>> symbol_of_cell[[5, 7, 11, 12]] = 3
        >>> dfa = DFA.from_transitions(4, ("none", "flag", "goal", "hole"),
        ...     {(0, 1): 1, (1, 2): 2, (0, 2): 3, (0, 3): 3, (1, 3): 3}, accepting=[2], dead=[3])
        >>> env = TransformedEnv(GymEnv("FrozenLake-v1", is_slippery=False), Compose(
        ...     LabelingTransform(lambda obs: symbol_of_cell[obs.argmax(-1)], dfa.alphabet),
        ...     AutomatonTransform(dfa), ProductReward(dfa, gamma=0.9)))
        >>> left, down, right = torch.eye(4, dtype=torch.long)[[0, 1, 2]]
        >>> actions = torch.stack([right] * 3 + [left] + [down] * 3 + [right])  # via cell 3 to 15
        >>> rollout = env.rollout(8, actions=actions)
        >>> rollout["next", "automaton_state"].tolist()
        [0, 0, 1, 1, 1, 1, 1, 2]
        >>> [round(r, 3) for r in rollout["next", "reward"].squeeze(-1).tolist()]
        [0.1, 0.1, 0.55, 0.05, 0.05, 0.05, 0.05, 1.0]
        >>> rollout["next", "env_reward"].squeeze(-1).tolist()  # FrozenLake's own reward
        [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0]
        >>> # stored transitions: the same rewards from ω and ω' alone
        >>> stored = rollout.exclude(("next", "reward"))
        >>> torch.equal(env.transform[-1](stored)["next", "reward"], rollout["next", "reward"])
        True
    """

    @dataclass
    class _AcceptedKeys:
        """Tensordict keys of :class:`ProductReward`, set with :meth:`ProductReward.set_keys`.

        Attributes:
            automaton_state: ω, long, read at the root (before) and in ``"next"`` (after).
                Defaults to ``"automaton_state"``.
            reward: the reward entry the product reward replaces. Defaults to ``"reward"``.
            env_reward: where the env's own reward is kept. Defaults to ``"env_reward"``.
        """

        automaton_state: NestedKey = "automaton_state"
        reward: NestedKey = "reward"
        env_reward: NestedKey = "env_reward"

    def __init__(
        self,
        dfa: DFA,
        gamma: float,
        *,
        accept_reward: float = 1.0,
        dead_reward: float = -1.0,
        shaping: bool = True,
        shaping_scale: float = 1.0,
        step_cost: float = 0.0,
        automaton_state_key: NestedKey = "automaton_state",
        reward_key: NestedKey = "reward",
        env_reward_key: NestedKey = "env_reward",
    ) -> None:
        if not isinstance(dfa, DFA):
            raise TypeError(f"dfa must be a torchrl_automaton DFA, got {type(dfa).__name__}")
        for name, value in (("accept_reward", accept_reward), ("dead_reward", dead_reward),
                            ("gamma", gamma), ("step_cost", step_cost), ("shaping_scale", shaping_scale)):
            if isinstance(value, bool) or not isinstance(value, (int, float)):
                raise TypeError(f"{name} must be a real number, got {type(value).__name__}")
            if not math.isfinite(value):
                raise ValueError(f"{name} must be finite, got {value}")
        if not 0.0 <= gamma <= 1.0:
            raise ValueError(f"gamma must lie in [0, 1], got {gamma}")
        if shaping_scale <= 0:
            raise ValueError(f"shaping_scale must be > 0, got {shaping_scale}")
        super().__init__()
        self.dfa = dfa
        self.accept_reward = float(accept_reward)
        self.dead_reward = float(dead_reward)
        self.shaping = bool(shaping)
        self.shaping_scale = float(shaping_scale)
        self.gamma = float(gamma)
        self.step_cost = float(step_cost)
        self.num_states = dfa.num_states
        self.tensor_keys = self._AcceptedKeys()
        self.set_keys(automaton_state=automaton_state_key, reward=reward_key, env_reward=env_reward_key)

        phi = potential(dfa)
        # reward[ω, ω']: the same float32 operations, element for element, as a table over (ω, σ).
        shaped = self.shaping_scale * (self.gamma * phi.unsqueeze(0) - phi.unsqueeze(1))
        otherwise = -self.step_cost + (shaped if self.shaping else 0.0)
        otherwise = torch.as_tensor(otherwise).expand(self.num_states, self.num_states)
        entered = torch.arange(self.num_states).expand(self.num_states, -1)
        reward = torch.where(dfa.accepting[entered], self.accept_reward,
                             torch.where(dfa.dead[entered], self.dead_reward, otherwise))
        # Flat [Q·Q], indexed by ω·Q + ω'.
        self.register_buffer("reward_table", reward.reshape(-1).float().contiguous(), persistent=False)

    # ------------------------------------------------------------------ keys
    def set_keys(self, **kwargs: NestedKey) -> ProductReward:
        """Rename tensordict entries, e.g. ``set_keys(reward=("agent", "reward"))``.

        ``None`` restores a default. Returns the transform. Specs of an env holding the
        transform are rebuilt on next access.
        """
        self.tensor_keys = renamed_keys(self, kwargs)
        keys = self.tensor_keys
        self.in_keys = [keys.automaton_state, keys.reward]
        self.out_keys = [keys.reward, keys.env_reward]
        specs_changed(self)
        return self

    # ------------------------------------------------------------------ reward
    def reward(self, omega: torch.Tensor, omega_next: torch.Tensor) -> torch.Tensor:
        """``r(ω, ω')`` for automaton states of one shape, float32 of that shape."""
        index = torch.add(omega_next, omega, alpha=self.num_states).reshape(-1)
        return self.reward_table.index_select(0, index).view(omega.shape)

    def symbol_table(self, delta: torch.Tensor | None = None) -> torch.Tensor:
        """The reward as a table over ``(ω, σ)``, float32 ``[Q, Σ]``: ``r(ω, δ[ω, σ])``.

        ``delta`` (long ``[Q, Σ]``, default ``self.dfa.delta``) is the transition table, e.g. an
        automaton transform's ``next_state_table.view(Q, Σ)``.
        """
        delta = self.dfa.delta if delta is None else delta
        omega = torch.arange(self.num_states, device=delta.device).unsqueeze(1).expand_as(delta)
        return self.reward(omega, delta.to(self.reward_table.device))

    def _step(self, tensordict: TensorDictBase, next_tensordict: TensorDictBase) -> TensorDictBase:
        keys = self.tensor_keys
        omega = tensordict.get(keys.automaton_state, None)
        omega_next = next_tensordict.get(keys.automaton_state, None)
        if omega is None or omega_next is None:
            raise ValueError(f"ProductReward needs {keys.automaton_state!r} before and after the step; put it "
                             "after the AutomatonTransform (and reset the env before stepping it)")
        reward = next_tensordict.get(keys.reward, None)
        env_reward = next_tensordict.get(keys.env_reward, None)
        if env_reward is None:
            if reward is None:
                raise ValueError(f"ProductReward needs the env's reward under {keys.reward!r} (or "
                                 f"{keys.env_reward!r}), found neither")
            env_reward = reward
            next_tensordict.set(keys.env_reward, env_reward)
        product = self.reward(omega, omega_next)
        if product.dtype != env_reward.dtype:
            product = product.to(env_reward.dtype)
        next_tensordict.set(keys.reward, _like(product, env_reward))
        return next_tensordict

    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        """Write the product reward of stored transitions (root ω, ``("next", ω')``) in place.

        ``("next", reward)`` becomes the product reward; the stored reward is first kept under
        ``("next", env_reward)`` unless that entry already exists (data collected through the
        transform). Returns the tensordict.

        Example:
            >>> import torch
            >>> from tensordict import TensorDict
            >>> from torchrl_automaton.automata import DFA
            >>> dfa = DFA.from_transitions(3, ("none", "a", "b"), {(0, 1): 1, (1, 2): 2}, accepting=[2])
            >>> data = TensorDict({"automaton_state": torch.tensor([0, 1, 1]), "next": {
            ...     "automaton_state": torch.tensor([1, 1, 2]), "reward": torch.zeros(3, 1)}}, [3])
            >>> ProductReward(dfa, 0.9, shaping=False, step_cost=0.1)(data)["next", "reward"].squeeze(-1).tolist()
            [-0.10000000149011612, -0.10000000149011612, 1.0]
        """
        if not isinstance(tensordict, TensorDictBase):
            raise TypeError(f"expected a TensorDict of transitions, got {type(tensordict).__name__}")
        nxt = tensordict.get("next", None)
        if nxt is None:
            raise ValueError("ProductReward needs the ('next', ...) entries of stored transitions")
        self._step(tensordict, nxt)
        return tensordict

    def _reset(self, tensordict: TensorDictBase, tensordict_reset: TensorDictBase) -> TensorDictBase:
        keys = self.tensor_keys
        # Declared as an observation, so it must exist from the reset on; no step, no reward.
        value = self.parent.full_reward_spec[keys.reward].zero()
        reset = tensordict.get(_reset_key("done"), None) if tensordict is not None else None
        previous = tensordict.get(keys.env_reward, None) if tensordict is not None else None
        if reset is not None and previous is not None:
            batch_shape = tensordict_reset.batch_size
            value = torch.where(_like(_as_batch(reset, batch_shape), previous), value, previous)
        tensordict_reset.set(keys.env_reward, value)
        return tensordict_reset

    def _reset_on_native_autoreset(self, tensordict: TensorDictBase,
                                   tensordict_reset: TensorDictBase) -> TensorDictBase:
        return self._reset(tensordict, tensordict_reset)

    # ------------------------------------------------------------------ specs
    def transform_output_spec(self, output_spec: Composite) -> Composite:
        keys = self.tensor_keys
        output_spec = output_spec.clone()
        observation_spec = output_spec["full_observation_spec"]
        if keys.automaton_state not in observation_spec.keys(True, True):
            raise ValueError(f"ProductReward reads {keys.automaton_state!r}, which is not in the env's observation "
                             "spec: put it after an AutomatonTransform (or set automaton_state_key)")
        state_spec = observation_spec[keys.automaton_state]
        n = getattr(getattr(state_spec, "space", None), "n", None)
        if isinstance(state_spec, Categorical) and n is not None and n != self.num_states:
            raise ValueError(f"{keys.automaton_state!r} takes {n} values but ProductReward's DFA has "
                             f"{self.num_states} states: give it the automaton transform's DFA")
        reward_spec = output_spec["full_reward_spec"]
        if keys.reward not in reward_spec.keys(True, True):
            raise ValueError(f"ProductReward replaces {keys.reward!r} but the env's reward spec has "
                             f"{list(reward_spec.keys(True, True))}")
        env_reward = reward_spec[keys.reward].clone()
        observation_spec[keys.env_reward] = env_reward
        # The product reward leaves the env's range (e.g. [0, 1] → −1 on a dead state).
        reward_spec[keys.reward] = Unbounded(shape=env_reward.shape, dtype=env_reward.dtype,
                                             device=env_reward.device)
        return output_spec

    def __repr__(self) -> str:
        return (f"{type(self).__name__}(states={self.num_states}, accept={self.accept_reward}, "
                f"dead={self.dead_reward}, shaping={self.shaping}, shaping_scale={self.shaping_scale}, "
                f"gamma={self.gamma}, step_cost={self.step_cost})")
