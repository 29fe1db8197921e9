"""Potential-based advice from a teacher's values, as a TorchRL reward transform.

Wiewiora, Cottrell and Elkan (2003) and Harutyunyan et al. (2015): adding

    F(s, ω, s', ω') = γ · Φ(s', ω') − Φ(s, ω)        (Φ(s', ω') = 0 when the step terminated)

to the reward leaves the optimal policies unchanged (Ng et al. 1999: over an episode the terms
telescope to ``−Φ(s_0, ω_0)`` plus a discounted tail), and unlike a fitted prior no TD update
overwrites it. With ``Φ(s, ω) = V_T(φ_s(s), ω)``, the teacher's state values through the
surrogate's abstraction, it tells the student *where the next subgoal is inside each ω*, which
the automaton-level ``Q_avg`` averages away.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import torch
from tensordict import TensorDictBase
from tensordict.utils import NestedKey
from torchrl.envs.transforms import Transform

from torchrl_automaton.transforms.keys import renamed_keys

__all__ = ["PotentialAdvice"]


class PotentialAdvice(Transform):
    """Add ``γ·Φ(φ(s'), ω') − Φ(φ(s), ω)`` to the reward; ``Φ`` is a table ``[S_abs, Q]``.

    Place it after an :class:`~torchrl_automaton.transforms.AutomatonTransform` (it reads the
    automaton state ω before and after the step) and after the
    :class:`~torchrl_automaton.transforms.ProductReward` it adds to. A terminated step's next potential is 0, so
    the advice of an episode telescopes whatever state it ends in; a truncated one (time limit)
    keeps ``γ·Φ(s')``, the value a bootstrapping learner continues from. Under CRM
    (``baseline=crm``), :func:`~torchrl_automaton.trainers.counterfactual_transitions` recomputes
    it for every counterfactual ω̃.

    Args:
        potential: float ``[S_abs, Q]``, e.g. ``teacher_state_values(teacher_table)``.
        gamma: the learner's discount (the advice is policy-invariant only for that γ).
        abstraction: φ_s, a callable from the ``position`` entry to long indices in
            ``[0, S_abs)`` (a :class:`~torchrl_automaton.surrogate.GridCoarsening` or
            :class:`~torchrl_automaton.surrogate.GridDiscretization`); ``None``: positions are
            already abstract indices.
        position_key, automaton_state_key, reward_key, terminated_key: the entries read
            (also settable with :meth:`set_keys`).

    Example:
        >>> import torch
        >>> from torchrl.envs import Compose, TransformedEnv
        >>> from torchrl_automaton.envs import make_env
        >>> from torchrl_automaton.surrogate import GridCoarsening
        >>> from torchrl_automaton.transforms import AutomatonTransform, ProductReward
        >>> base = make_env("dungeon_quest", batch_size=[2])
        >>> dfa = base.task_dfa()
        >>> values = torch.rand(25, dfa.num_states)
        >>> env = TransformedEnv(base, Compose(AutomatonTransform(dfa), ProductReward(dfa, 0.99),
        ...                                    PotentialAdvice(values, 0.99, GridCoarsening((10, 10), 2))))
        >>> td = env.rollout(3)
        >>> td["next", "reward"].shape
        torch.Size([2, 3, 1])
    """

    @dataclass(frozen=True)
    class _AcceptedKeys:
        position: NestedKey = "position"
        automaton_state: NestedKey = "automaton_state"
        reward: NestedKey = "reward"
        terminated: NestedKey = "terminated"

    def __init__(self, potential: torch.Tensor, gamma: float,
                 abstraction: Callable[[torch.Tensor], torch.Tensor] | None = None, *,
                 position_key: NestedKey = "position", automaton_state_key: NestedKey = "automaton_state",
                 reward_key: NestedKey = "reward", terminated_key: NestedKey = "terminated") -> None:
        if not isinstance(potential, torch.Tensor) or not potential.dtype.is_floating_point or potential.ndim != 2:
            raise TypeError("potential must be a float tensor [num_abstract_states, num_automaton_states], got "
                            f"{potential.dtype if isinstance(potential, torch.Tensor) else type(potential).__name__}"
                            + (f" of shape {tuple(potential.shape)}" if isinstance(potential, torch.Tensor) else ""))
        if not bool(torch.isfinite(potential).all()):
            raise ValueError("potential must be finite everywhere")
        if isinstance(gamma, bool) or not isinstance(gamma, (int, float)) or not 0.0 <= gamma <= 1.0:
            raise ValueError(f"gamma must be a number in [0, 1], got {gamma!r}")
        if abstraction is not None and not callable(abstraction):
            raise TypeError(f"abstraction must be a callable position → abstract index, got "
                            f"{type(abstraction).__name__}")
        super().__init__()
        self.register_buffer("potential", potential.detach().clone())
        self.gamma = float(gamma)
        self.abstraction = abstraction
        self.tensor_keys = self._AcceptedKeys()
        self.set_keys(position=position_key, automaton_state=automaton_state_key, reward=reward_key,
                      terminated=terminated_key)

    def set_keys(self, **kwargs: NestedKey) -> PotentialAdvice:
        """Rename the entries read, e.g. ``set_keys(position="cell")``; returns the transform."""
        self.tensor_keys = renamed_keys(self, kwargs)
        keys = self.tensor_keys
        self.in_keys = [keys.position, keys.automaton_state, keys.reward]
        self.out_keys = [keys.reward]
        return self

    def values(self, position: torch.Tensor, omega: torch.Tensor) -> torch.Tensor:
        """``Φ(φ(s), ω)`` for a batch of positions and automaton states ``[*B]``."""
        cells = position if self.abstraction is None else self.abstraction(position)
        S, Q = self.potential.shape
        if cells.dtype != torch.long or cells.shape != omega.shape:
            raise ValueError(f"the abstraction must map positions to long indices of the automaton state's shape "
                             f"{tuple(omega.shape)}, got {cells.dtype} {tuple(cells.shape)}")
        if cells.numel() and (int(cells.min()) < 0 or int(cells.max()) >= S):
            raise ValueError(f"abstract states must lie in [0, {S}) (the potential's rows), got "
                             f"[{int(cells.min())}, {int(cells.max())}]")
        return self.potential[cells, omega]

    def _step(self, tensordict: TensorDictBase, next_tensordict: TensorDictBase) -> TensorDictBase:
        keys = self.tensor_keys
        # One lookup per entry: listing the nested keys on every step would cost more than the advice.
        entries = [source.get(key, None) for source, key in (
            (tensordict, keys.position), (tensordict, keys.automaton_state), (next_tensordict, keys.position),
            (next_tensordict, keys.automaton_state), (next_tensordict, keys.reward))]
        missing = [key for key, value in zip((keys.position, keys.automaton_state, keys.position,
                                              keys.automaton_state, keys.reward), entries) if value is None]
        if missing:
            raise ValueError(f"PotentialAdvice needs {missing[0]!r} before and after the step; put it after the "
                             "AutomatonTransform")
        position, omega, position_next, omega_next, reward = entries
        before = self.values(position, omega)
        after = self.values(position_next, omega_next)
        terminated = next_tensordict.get(keys.terminated, None)
        if terminated is not None:
            after = torch.where(terminated.reshape(omega.shape), torch.zeros_like(after), after)
        advice = (self.gamma * after - before).to(reward.dtype)
        next_tensordict.set(keys.reward, reward + advice.reshape(*advice.shape, *([1] * (reward.ndim - advice.ndim))))
        return next_tensordict

    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        """Add the advice to stored transitions (root ``s, ω`` and ``("next", …)``) in place."""
        self._step(tensordict, tensordict.get("next"))
        return tensordict

    def extra_repr(self) -> str:
        return f"potential={tuple(self.potential.shape)}, gamma={self.gamma}, abstraction={self.abstraction!r}"
