"""What each baseline trains on: the agent's env (:func:`make_agent_env`) and CRM's extra data.

``distill``, ``no_distill`` and ``crm`` see env ⊗ DFA with the product reward; pass the learned
DFA or ``env.task_dfa()`` for "the method with the ground-truth automaton". ``no_automaton``
and ``qas`` see the env as it is (its own reward); ``qas`` also reads ``task_flags``.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import torch
from tensordict import TensorDictBase
from torchrl.envs import Compose, EnvBase, Transform, TransformedEnv

from torchrl_automaton.automata import DFA
from torchrl_automaton.trainers.config import TrainConfig
from torchrl_automaton.transforms import AutomatonTransform, ProductReward

__all__ = [
    "AUTOMATON_BASELINES",
    "counterfactual_transitions",
    "find_automaton_transform",
    "find_product_reward",
    "make_agent_env",
    "reward_transforms_after",
]

#: baselines whose agent sees ω and learns from the product reward
AUTOMATON_BASELINES: tuple[str, ...] = ("distill", "no_distill", "crm")

#: the options of :func:`make_agent_env` that go to its :class:`ProductReward`
REWARD_OPTIONS: tuple[str, ...] = ("gamma", "step_cost", "shaping", "shaping_scale", "accept_reward", "dead_reward")


def make_agent_env(env: EnvBase, cfg: TrainConfig, dfa: DFA | None = None, *, advice: Transform | None = None,
                   product_reward: bool = True, **options: Any) -> EnvBase:
    """Wrap a benchmark/surrogate env for ``cfg.baseline``.

    Automaton baselines get ``Compose(AutomatonTransform(dfa, onehot=True, ...),
    ProductReward(dfa, gamma=cfg.gamma, ...))``, followed by ``advice`` (a reward transform such
    as :class:`~torchrl_automaton.transforms.PotentialAdvice`) when given. ``options`` named in
    :data:`REWARD_OPTIONS` (``gamma``, ``step_cost``, ``shaping``, ``shaping_scale``,
    ``accept_reward``, ``dead_reward``) go to the :class:`ProductReward`, the others (``onehot``,
    ``terminate``, keys, ...) to the :class:`AutomatonTransform`. With ``product_reward=False``
    there is no :class:`ProductReward`: the agent learns from the env's own reward with ω in
    its state (reward options are then refused). ``no_automaton`` and ``qas`` get ``env``
    unchanged (and refuse a ``dfa``, ``advice`` or options, which they would silently ignore).

    Example:
        >>> from torchrl_automaton.envs import make_env
        >>> from torchrl_automaton.trainers import DQNConfig
        >>> base = make_env("dungeon_quest", role="teacher", batch_size=[2])
        >>> env = make_agent_env(base, DQNConfig(baseline="no_distill"), base.task_dfa())
        >>> "automaton_onehot" in env.observation_spec.keys()
        True
        >>> make_agent_env(base, DQNConfig(baseline="crm"))
        Traceback (most recent call last):
        ...
        ValueError: baseline 'crm' needs a dfa (a learned one, or env.task_dfa() for the ground truth)
    """
    if not isinstance(env, EnvBase):
        raise TypeError(f"env must be a TorchRL EnvBase, got {type(env).__name__}")
    cfg.validate()
    if cfg.baseline in AUTOMATON_BASELINES:
        if dfa is None:
            raise ValueError(f"baseline {cfg.baseline!r} needs a dfa (a learned one, or env.task_dfa() for the "
                             "ground truth)")
        reward_options = {name: options.pop(name) for name in REWARD_OPTIONS if name in options}
        if not product_reward and reward_options:
            raise ValueError(f"product_reward=False uses the env's own reward; got the product reward options "
                             f"{sorted(reward_options)} it would ignore")
        transforms = [AutomatonTransform(dfa, **({"onehot": True} | options))]
        if product_reward:
            transforms.append(ProductReward(dfa, **({"gamma": cfg.gamma} | reward_options)))
        if advice is not None:
            transforms.append(advice)
        return TransformedEnv(env, transforms[0] if len(transforms) == 1 else Compose(*transforms))
    if dfa is not None or advice is not None or options:
        raise ValueError(f"baseline {cfg.baseline!r} uses the env's own reward and no automaton; "
                         "got a dfa/transform options it would ignore")
    return env


def find_automaton_transform(env: EnvBase) -> AutomatonTransform | None:
    """The (outermost) :class:`AutomatonTransform` of a ``TransformedEnv`` chain, or ``None``.

    Example:
        >>> from torchrl_automaton.envs import make_env
        >>> from torchrl_automaton.trainers import DQNConfig
        >>> base = make_env("dungeon_quest", role="teacher")
        >>> find_automaton_transform(make_agent_env(base, DQNConfig(), base.task_dfa())).num_states
        8
    """
    return next((t for t in reversed(_transform_chain(env)) if isinstance(t, AutomatonTransform)), None)


def find_product_reward(env: EnvBase) -> ProductReward | None:
    """The (outermost) :class:`ProductReward` of a ``TransformedEnv`` chain, or ``None``.

    Example:
        >>> from torchrl_automaton.envs import make_env
        >>> from torchrl_automaton.trainers import DQNConfig
        >>> base = make_env("dungeon_quest", role="teacher")
        >>> find_product_reward(make_agent_env(base, DQNConfig(gamma=0.9), base.task_dfa(), step_cost=0.01))
        ProductReward(states=8, accept=1.0, dead=-1.0, shaping=True, shaping_scale=1.0, gamma=0.9, step_cost=0.01)
    """
    return next((t for t in reversed(_transform_chain(env)) if isinstance(t, ProductReward)), None)


def _transform_chain(env: EnvBase) -> list[Transform]:
    """Every transform of a ``TransformedEnv`` chain (nested envs, ``Compose`` flattened), in the
    order a step runs them."""
    chain = []
    while isinstance(env, TransformedEnv):
        transforms = list(env.transform) if isinstance(env.transform, Compose) else [env.transform]
        chain = transforms + chain
        env = env.base_env
    return chain


def counterfactual_transitions(batch: TensorDictBase, automaton: AutomatonTransform,
                               reward_transforms: Sequence[Transform] = ()) -> TensorDictBase:
    """Counterfactual reward-machine experience (CRM, Toro Icarte et al. 2018/2022).

    For each of the B real transitions ``(s, ω, a, σ, s')`` of a flat ``batch`` ``[B]``, emit one
    transition per automaton state ω̃ ∈ Ω: ``ω̃ → δ(ω̃, σ)``, with its termination and its
    reward, the environment part (``s, a, σ, s'``) unchanged. The result is ``[|Ω|·B]``,
    ω̃-major (rows ``q·B … q·B + B − 1`` use ω̃ = q), and contains the real transitions
    themselves (at ω̃ = the real ω).

    Rewards: the ``reward_transforms`` (:func:`reward_transforms_after`: the env's
    :class:`~torchrl_automaton.transforms.ProductReward`, which sets the reward of ``(ω̃,
    δ(ω̃, σ))``, then the transforms after it that write the reward, e.g.
    :class:`~torchrl_automaton.transforms.PotentialAdvice`, whose advice depends on ω) are
    recomputed on every row by their ``_step``, with the row's ω̃, ``δ(ω̃, σ)`` and
    termination, in order. Whatever else the real reward holds beyond what those transforms
    give the real transition (a term added outside the env's transforms) is added to every row
    unchanged. Without ``reward_transforms`` (no product reward: the env's own reward) every
    row keeps the real reward.

    Termination: the automaton's flag of ``(ω̃, σ)`` OR-ed with the *env's own* termination,
    which the product env does not store separately; it is recovered as "terminated although
    the automaton did not terminate the real ``(ω, σ)``". When both ended the real step, the
    env's part cannot be told apart and is taken to be the automaton's. ``truncated`` is kept.

    Args:
        batch: transitions with root ``automaton_state`` and ``("next", label / reward /
            terminated / done / automaton_state)`` (and ``automaton_onehot`` if the transform
            writes it), as a collector over env ⊗ ``automaton`` produces them.
        automaton: the env's :class:`AutomatonTransform` (its transition and termination tables).
        reward_transforms: transforms to recompute per row, in order, the first a
            :class:`~torchrl_automaton.transforms.ProductReward` (each is called as
            ``t._step(rows, rows["next"])``, so it must be a pure function of the transition,
            as reward transforms are).

    Example:
        >>> import torch
        >>> from tensordict import TensorDict
        >>> from torchrl_automaton.automata import DFA
        >>> dfa = DFA.from_transitions(3, ("none", "a", "b"), {(0, 1): 1, (1, 2): 2}, accepting=[2])
        >>> from torchrl_automaton.transforms import ProductReward
        >>> t = AutomatonTransform(dfa)
        >>> real = TensorDict({"automaton_state": torch.tensor([0]), "next": {
        ...     "label": torch.tensor([2]), "automaton_state": torch.tensor([0]),
        ...     "reward": torch.zeros(1, 1), "terminated": torch.zeros(1, 1, dtype=torch.bool),
        ...     "done": torch.zeros(1, 1, dtype=torch.bool)}}, [1])
        >>> cf = counterfactual_transitions(real, t, [ProductReward(dfa, 0.9, shaping=False)])
        >>> cf["automaton_state"].tolist(), cf["next", "automaton_state"].tolist()
        ([0, 1, 2], [0, 2, 2])
        >>> cf["next", "reward"].squeeze(-1).tolist(), cf["next", "terminated"].squeeze(-1).tolist()
        ([0.0, 1.0, 1.0], [False, True, True])
    """
    if not isinstance(automaton, AutomatonTransform):
        raise TypeError(f"automaton must be an AutomatonTransform, got {type(automaton).__name__}")
    if not isinstance(batch, TensorDictBase) or batch.batch_dims != 1:
        raise ValueError("batch must be a flat TensorDict of transitions [B] (reshape(-1) a collector batch), "
                         f"got {type(batch).__name__} with batch_size "
                         f"{getattr(batch, 'batch_size', None)}")
    reward_transforms = list(reward_transforms)
    if reward_transforms and not isinstance(reward_transforms[0], ProductReward):
        raise TypeError("the first of reward_transforms must be the ProductReward (it sets the reward the "
                        f"others add to), got {type(reward_transforms[0]).__name__}")
    keys = automaton.tensor_keys
    for key in (keys.automaton_state, ("next", keys.label), ("next", keys.terminated), ("next", keys.done)):
        if key not in batch.keys(True, True):
            raise ValueError(f"counterfactual_transitions needs the entry {key!r} in batch")
    reward_key = reward_transforms[0].tensor_keys.reward if reward_transforms else None
    if reward_key is not None and ("next", reward_key) not in batch.keys(True, True):
        raise ValueError(f"counterfactual_transitions needs ('next', {reward_key!r}) in batch")
    B, Q, S = batch.shape[0], automaton.num_states, automaton.num_symbols
    sigma = automaton._symbols(batch.get(("next", keys.label)), batch.batch_size)
    omega_real = batch.get(keys.automaton_state).reshape(B).long()
    real_term = automaton.terminal_table[omega_real * S + sigma]
    terminated = batch.get(("next", keys.terminated))
    env_term = terminated.reshape(B, -1).any(-1) & ~real_term
    truncated = batch.get(("next", "truncated"), None)

    out = batch.expand(Q, B).clone().reshape(Q * B)
    omega = torch.arange(Q).repeat_interleave(B)
    flat = omega * S + sigma.repeat(Q)
    nxt_omega = automaton.next_state_table[flat]
    out.set(keys.automaton_state, omega)
    out.set(("next", keys.automaton_state), nxt_omega)
    if automaton.onehot:
        out.set(keys.automaton_onehot, automaton.onehot_table[omega])
        out.set(("next", keys.automaton_onehot), automaton.onehot_table[nxt_omega])
    term = (automaton.terminal_table[flat] | env_term.repeat(Q)).reshape(Q * B, *terminated.shape[1:])
    out.set(("next", keys.terminated), term)
    done = term if truncated is None else term | truncated.repeat(Q, *([1] * (truncated.ndim - 1)))
    out.set(("next", keys.done), done.reshape(out.get(("next", keys.done)).shape))
    if reward_transforms:
        reward = batch.get(("next", reward_key))
        for transform in reward_transforms:
            transform._step(out, out.get("next"))
        # The real rows recomputed must give the real reward; what they lack is a term added
        # outside these transforms, kept on every row.
        cf_reward = out.get(("next", reward_key))
        real = torch.arange(B) + omega_real * B
        added = reward.reshape(B) - cf_reward.reshape(Q * B)[real]
        out.set(("next", reward_key), cf_reward + added.repeat(Q).reshape(cf_reward.shape))
    return out


def reward_transforms_after(env: EnvBase, automaton: AutomatonTransform) -> list[Transform]:
    """The :class:`ProductReward` after ``automaton`` in ``env``'s chain and the transforms after
    it that write its reward entry, in the order they run (what :func:`counterfactual_transitions`
    recomputes per row); ``[]`` without a product reward (the env's own reward).

    Example:
        >>> import torch
        >>> from torchrl.envs import Compose, TransformedEnv
        >>> from torchrl_automaton.envs import make_env
        >>> from torchrl_automaton.transforms import PotentialAdvice, ProductReward
        >>> base = make_env("dungeon_quest", role="teacher")
        >>> automaton = AutomatonTransform(base.task_dfa())
        >>> reward = ProductReward(base.task_dfa(), 0.99)
        >>> advice = PotentialAdvice(torch.zeros(25, automaton.num_states), 0.99)
        >>> env = TransformedEnv(base, Compose(automaton, reward, advice))
        >>> reward_transforms_after(env, automaton) == [reward, advice]
        True
    """
    chain = _transform_chain(env)
    position = next((i for i, t in enumerate(chain) if t is automaton), None)
    if position is None:
        raise ValueError("automaton is not one of env's transforms")
    after = chain[position + 1:]
    start = next((i for i, t in enumerate(after) if isinstance(t, ProductReward)), None)
    if start is None:
        return []
    product = after[start]
    key = product.tensor_keys.reward
    return [product] + [t for t in after[start + 1:] if key in t.out_keys]
