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
from torchrl_automaton.transforms import AutomatonTransform

__all__ = [
    "AUTOMATON_BASELINES",
    "counterfactual_transitions",
    "find_automaton_transform",
    "make_agent_env",
    "reward_transforms_after",
]

#: baselines whose agent sees ω and learns from the product reward
AUTOMATON_BASELINES: tuple[str, ...] = ("distill", "no_distill", "crm")


def make_agent_env(env: EnvBase, cfg: TrainConfig, dfa: DFA | None = None, *, advice: Transform | None = None,
                   **transform_kwargs: Any) -> EnvBase:
    """Wrap a benchmark/surrogate env for ``cfg.baseline``.

    Automaton baselines get ``AutomatonTransform(dfa, onehot=True, product_reward=True,
    gamma=cfg.gamma, **transform_kwargs)``, followed by ``advice`` (a reward transform such as
    :class:`~torchrl_automaton.transforms.PotentialAdvice`) when given; ``no_automaton`` and
    ``qas`` get ``env`` unchanged (and refuse a ``dfa`` or ``advice``, which they would
    silently ignore).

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
        kwargs = {"onehot": True, "product_reward": True, "gamma": cfg.gamma} | transform_kwargs
        automaton = AutomatonTransform(dfa, **kwargs)
        return TransformedEnv(env, automaton if advice is None else Compose(automaton, advice))
    if dfa is not None or advice is not None or transform_kwargs:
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
    transition per automaton state ω̃ ∈ Ω: ``ω̃ → δ(ω̃, σ)``, with the product reward of
    ``(ω̃, σ)`` and its termination, the environment part (``s, a, σ, s'``) unchanged. The
    result is ``[|Ω|·B]``, ω̃-major (rows ``q·B … q·B + B − 1`` use ω̃ = q), and contains the
    real transitions themselves (at ω̃ = the real ω).

    Reward terms added after the automaton are kept. The ``reward_transforms`` (the
    transforms after the automaton that write the reward, :func:`reward_transforms_after`;
    e.g. :class:`~torchrl_automaton.transforms.PotentialAdvice`, whose advice depends on ω) are
    recomputed on every row by their ``_step``, with the row's ω̃, ``δ(ω̃, σ)`` and termination,
    in order. Whatever else the real reward holds beyond the product reward of the real
    ``(ω, σ)`` passed through those transforms (a term added outside the env's transforms) is
    added to every row unchanged.

    Termination: the automaton's flag of ``(ω̃, σ)`` OR-ed with the *env's own* termination,
    which the product env does not store separately; it is recovered as "terminated although
    the automaton did not terminate the real ``(ω, σ)``". When both ended the real step, the
    env's part cannot be told apart and is taken to be the automaton's. ``truncated`` is kept.

    Args:
        batch: transitions with root ``automaton_state`` and ``("next", label / reward /
            terminated / done / automaton_state)`` (and ``automaton_onehot`` if the transform
            writes it), as a collector over env ⊗ ``automaton`` produces them.
        automaton: the env's :class:`AutomatonTransform` (its reward and termination tables).
        reward_transforms: transforms to recompute per row, applied in order to the product
            reward (each is called as ``t._step(rows, rows["next"])``, so it must be a pure
            function of the transition, as reward transforms are).

    Example:
        >>> import torch
        >>> from tensordict import TensorDict
        >>> from torchrl_automaton.automata import DFA
        >>> dfa = DFA.from_transitions(3, ("none", "a", "b"), {(0, 1): 1, (1, 2): 2}, accepting=[2])
        >>> t = AutomatonTransform(dfa, product_reward=True, shaping=False)
        >>> real = TensorDict({"automaton_state": torch.tensor([0]), "next": {
        ...     "label": torch.tensor([2]), "automaton_state": torch.tensor([0]),
        ...     "reward": torch.zeros(1, 1), "terminated": torch.zeros(1, 1, dtype=torch.bool),
        ...     "done": torch.zeros(1, 1, dtype=torch.bool)}}, [1])
        >>> cf = counterfactual_transitions(real, t)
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
    keys = automaton.tensor_keys
    for key in (keys.automaton_state, ("next", keys.label), ("next", keys.terminated), ("next", keys.done)):
        if key not in batch.keys(True, True):
            raise ValueError(f"counterfactual_transitions needs the entry {key!r} in batch")
    if automaton.product_reward and ("next", keys.reward) not in batch.keys(True, True):
        raise ValueError(f"counterfactual_transitions needs ('next', {keys.reward!r}) in batch")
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
    if automaton.product_reward:
        reward = batch.get(("next", keys.reward))
        cf_reward = automaton.reward_table[flat].to(reward.dtype).reshape(Q * B, *reward.shape[1:])
        out.set(("next", keys.reward), cf_reward)
        for transform in reward_transforms:
            transform._step(out, out.get("next"))
        # The real rows recomputed must give the real reward; what they lack is a term added
        # outside these transforms, kept on every row.
        real = torch.arange(B) + omega_real * B
        added = reward.reshape(B) - out.get(("next", keys.reward)).reshape(Q * B)[real]
        out.set(("next", keys.reward), out.get(("next", keys.reward)) + added.repeat(Q).reshape(cf_reward.shape))
    return out


def reward_transforms_after(env: EnvBase, automaton: AutomatonTransform) -> list[Transform]:
    """The transforms after ``automaton`` in ``env``'s chain that write its reward entry, in
    the order they run (what :func:`counterfactual_transitions` recomputes per row).

    Example:
        >>> import torch
        >>> from torchrl.envs import Compose, TransformedEnv
        >>> from torchrl_automaton.envs import make_env
        >>> from torchrl_automaton.transforms import PotentialAdvice
        >>> base = make_env("dungeon_quest", role="teacher")
        >>> automaton = AutomatonTransform(base.task_dfa(), product_reward=True)
        >>> advice = PotentialAdvice(torch.zeros(25, automaton.num_states), 0.99)
        >>> env = TransformedEnv(base, Compose(automaton, advice))
        >>> reward_transforms_after(env, automaton) == [advice]
        True
    """
    chain = _transform_chain(env)
    position = next((i for i, t in enumerate(chain) if t is automaton), None)
    if position is None:
        raise ValueError("automaton is not one of env's transforms")
    after = chain[position + 1:]
    reward = automaton.tensor_keys.reward
    return [t for t in after if reward in t.out_keys]
