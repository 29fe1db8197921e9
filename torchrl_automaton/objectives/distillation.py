"""Automaton distillation as a TorchRL value estimator (paper §4.3).

:class:`DistillationEstimator` wraps the value estimator a loss built for itself (TD(0) by
default) and blends its target ``y`` with the teacher's automaton-level value::

    y' = β·Q_avg[ω, σ] + (1 − β)·y,      β = ρ ** η[ω, σ]   (β = 0 where the teacher never saw (ω, σ))

ω is the automaton state before the step (root ``"automaton_state"``), σ the step's label
(``("next", "label")``) and η the number of times the student has trained on ``(ω, σ)``.
Every TorchRL loss used here (``DQNLoss``, ``DDPGLoss``, ``TD3Loss``) obtains its TD target from
``self.value_estimator.value_estimate(...)`` exactly once per ``forward``, so overriding
``value_estimate`` is the single hook that serves all three without copying their ``forward``.
"""

from __future__ import annotations

import torch
from tensordict import TensorDictBase
from tensordict.utils import NestedKey, unravel_key
from torchrl.objectives import DDPGLoss, DQNLoss, LossModule, TD3Loss
from torchrl.objectives.value import ValueEstimatorBase

from torchrl_automaton.objectives.automaton_q import AutomatonQ, _check_index

__all__ = [
    "DistillationDDPGLoss",
    "DistillationDQNLoss",
    "DistillationEstimator",
    "DistillationTD3Loss",
    "init_table_from_automaton_q",
]


def _check_rho(rho: float | torch.Tensor) -> float:
    if isinstance(rho, torch.Tensor):
        if rho.numel() != 1 or not rho.dtype.is_floating_point and rho.dtype not in (torch.int64, torch.int32):
            raise TypeError(f"rho must be a float or a scalar tensor, got tensor {list(rho.shape)} {rho.dtype}")
        rho = rho.item()
    if isinstance(rho, bool) or not isinstance(rho, (int, float)):
        raise TypeError(f"rho must be a float in [0, 1], got {type(rho).__name__}")
    rho = float(rho)
    if not 0.0 <= rho <= 1.0:  # also rejects NaN
        raise ValueError(f"rho must lie in [0, 1], got {rho}")
    return rho


class DistillationEstimator(ValueEstimatorBase):
    r"""Blend a loss's own TD target with the teacher's ``Q_avg[ω, σ]``: ``β·Q_avg + (1 − β)·y``.

    Args:
        base: the value estimator whose target ``y`` is blended (e.g. the ``TD0Estimator``
            that ``DQNLoss`` builds). Keys (``set_keys``), ``gamma`` and the value network are
            the base's; this class adds only the blend.
        automaton_q: the teacher table (:class:`AutomatonQ`); its ``q_avg`` and ``counts`` are
            copied into buffers.
        rho: decay ρ ∈ [0, 1] of the teacher's weight ``β = ρ ** η``.

    Keyword Args:
        automaton_state_key: ω, the automaton state *before* the step. Defaults to
            ``"automaton_state"`` (the root entry written by ``AutomatonTransform``).
        label_key: σ, the step's label. Defaults to ``("next", "label")``.
        min_teacher_count: pairs the teacher saw fewer times than this get β = 0 (≥ 1;
            default 1, i.e. exactly the pairs never seen).

    Semantics (decided here, see ``docs/distillation.md``):

    * β of a sample is ``ρ ** η[ω, σ]`` with η read *before* the current batch is counted,
      as in the reference code: the first batch that contains a pair trains on the pure
      teacher value (β = ρ⁰ = 1, also for ρ = 0 since 0⁰ = 1), and every sample of one batch
      uses the same η. β = 0 wherever ``counts[ω, σ] < min_teacher_count``.
    * η is incremented by the multiset of ``(ω, σ)`` in the batch, once per call of
      :meth:`value_estimate` (or :meth:`forward`) *while the module is in training mode*
      (``loss.train()``, the default). ``loss.eval()`` freezes η, e.g. to compute targets
      for logging. Each of ``DQNLoss``/``DDPGLoss``/``TD3Loss`` calls ``value_estimate``
      exactly once per ``forward``.
    * The tables (``q_avg``, ``teacher_counts``, ``eta``) and ``rho`` are buffers: they are in
      the loss's ``state_dict`` (as ``_value_estimator.*``), move with ``.to(device)`` and never
      receive gradients; the teacher term is a constant, the ``(1 − β)·y`` term keeps whatever
      gradient the base target has.

    Example:
        >>> import torch
        >>> from tensordict import TensorDict
        >>> from torchrl.data import Categorical
        >>> from torchrl.modules import QValueActor
        >>> from torchrl.objectives import DQNLoss
        >>> from torchrl_automaton.objectives import AutomatonQ, DistillationEstimator
        >>> aq = AutomatonQ(torch.tensor([[0.0, 5.0]]), torch.tensor([[0, 3]]))
        >>> net = QValueActor(torch.nn.Linear(2, 3), in_keys=["observation"], spec=Categorical(3))
        >>> loss = DQNLoss(net, action_space=Categorical(3))
        >>> loss.make_value_estimator(gamma=0.9)
        >>> _ = loss.make_value_estimator(DistillationEstimator(loss.value_estimator, aq, rho=0.5))
        >>> batch = TensorDict({
        ...     "observation": torch.zeros(2, 2), "action": torch.tensor([0, 1]),
        ...     "automaton_state": torch.tensor([0, 0]),
        ...     "next": {"observation": torch.zeros(2, 2), "reward": torch.zeros(2, 1),
        ...              "done": torch.zeros(2, 1, dtype=torch.bool),
        ...              "terminated": torch.zeros(2, 1, dtype=torch.bool),
        ...              "label": torch.tensor([1, 1])},
        ... }, batch_size=[2])
        >>> loss.value_estimator.beta(batch).tolist()   # η = 0: pure teacher
        [1.0, 1.0]
        >>> _ = loss(batch)                               # trains once on (0, 1) twice
        >>> loss.value_estimator.eta.tolist(), loss.value_estimator.beta(batch).tolist()
        ([[0, 2]], [0.25, 0.25])
    """

    def __init__(
        self,
        base: ValueEstimatorBase,
        automaton_q: AutomatonQ,
        rho: float | torch.Tensor,
        *,
        automaton_state_key: NestedKey = "automaton_state",
        label_key: NestedKey = ("next", "label"),
        min_teacher_count: int = 1,
    ) -> None:
        if not isinstance(base, ValueEstimatorBase):
            raise TypeError(f"base must be a torchrl ValueEstimatorBase, got {type(base).__name__}")
        if isinstance(base, DistillationEstimator):
            raise TypeError("base is already a DistillationEstimator; wrap its .base instead")
        if not isinstance(automaton_q, AutomatonQ):
            raise TypeError(f"automaton_q must be an AutomatonQ, got {type(automaton_q).__name__}")
        rho = _check_rho(rho)
        if isinstance(min_teacher_count, bool) or not isinstance(min_teacher_count, int) or min_teacher_count < 1:
            raise ValueError(f"min_teacher_count must be an int >= 1, got {min_teacher_count!r}")
        device = next((b.device for b in base.buffers()), None)
        super().__init__(value_network=base.value_network, device=device)
        self.base = base
        self.automaton_state_key = unravel_key(automaton_state_key)
        self.label_key = unravel_key(label_key)
        self.min_teacher_count = min_teacher_count
        self.register_buffer("q_avg", automaton_q.q_avg.to(device))
        self.register_buffer("teacher_counts", automaton_q.counts.to(device))
        self.register_buffer("eta", torch.zeros_like(self.teacher_counts))
        self.register_buffer("rho", torch.tensor(rho, dtype=torch.float64, device=device))

    # The wrapper has no keys, network or hyper-parameters of its own: all are the base's,
    # so that a loss's set_keys() and gamma keep working on the estimator it built.
    @property
    def value_network(self):  # type: ignore[override]
        return self.base.value_network

    @property
    def tensor_keys(self):  # type: ignore[override]
        return self.base.tensor_keys

    def set_keys(self, **kwargs) -> None:
        self.base.set_keys(**kwargs)

    @property
    def in_keys(self):  # type: ignore[override]
        keys = list(self.base.in_keys)
        return keys + [k for k in (self.automaton_state_key, self.label_key) if k not in keys]

    @property
    def out_keys(self):  # type: ignore[override]
        return self.base.out_keys

    @property
    def num_states(self) -> int:
        return self.q_avg.shape[0]

    @property
    def alphabet_size(self) -> int:
        return self.q_avg.shape[1]

    @property
    def automaton_q(self) -> AutomatonQ:
        """The teacher table currently held (e.g. after ``load_state_dict``), as an :class:`AutomatonQ`."""
        return AutomatonQ(self.q_avg.detach().cpu(), self.teacher_counts.detach().cpu())

    # ------------------------------------------------------------------ blend
    def _flat_pairs(self, tensordict: TensorDictBase) -> torch.Tensor:
        batch_shape = tensordict.batch_size
        omega = _check_index(
            f"automaton_state ({self.automaton_state_key!r})",
            tensordict.get(self.automaton_state_key),
            self.num_states,
            batch_shape,
        )
        sigma = _check_index(
            f"label ({self.label_key!r})", tensordict.get(self.label_key), self.alphabet_size, batch_shape
        )
        return (omega * self.alphabet_size + sigma).to(self.eta.device)

    def _beta_flat(self, flat: torch.Tensor) -> torch.Tensor:
        seen = self.teacher_counts.view(-1)[flat] >= self.min_teacher_count
        # torch.pow(0., 0) == 1: with ρ = 0 the first batch of a pair still trains on the teacher.
        beta = torch.pow(self.rho, self.eta.view(-1)[flat])
        return torch.where(seen, beta, torch.zeros_like(beta))

    def beta(self, tensordict: TensorDictBase) -> torch.Tensor:
        """β of every sample of ``tensordict`` (shape ``batch_size``, float64); counts nothing."""
        with torch.no_grad():
            return self._beta_flat(self._flat_pairs(tensordict)).reshape(tensordict.batch_size)

    def blend(self, tensordict: TensorDictBase, target: torch.Tensor) -> torch.Tensor:
        """``β·Q_avg[ω,σ] + (1 − β)·target``, then count the batch into η in training mode.

        ``target`` has shape ``batch_size`` or ``batch_size + [1]`` (TorchRL's TD targets).
        """
        batch_shape = tensordict.batch_size
        if target.shape == batch_shape + (1,):
            view = (*batch_shape, 1)
        elif target.shape == batch_shape:
            view = tuple(batch_shape)
        else:
            raise ValueError(
                f"target must have shape {list(batch_shape)} or {list(batch_shape) + [1]}, got {list(target.shape)}"
            )
        with torch.no_grad():
            flat = self._flat_pairs(tensordict)
            beta = self._beta_flat(flat).to(target.dtype).reshape(view)
            teacher = self.q_avg.view(-1)[flat].to(target.dtype).reshape(view)
            if self.training:
                self.eta.view(-1).index_add_(0, flat, torch.ones_like(flat))
        # Exact at the extremes: β = 0 gives 0 + 1·y = y and β = 1 gives Q_avg + 0·y = Q_avg.
        return beta * teacher + (1 - beta) * target

    # ------------------------------------------------------ estimator API
    def value_estimate(
        self,
        tensordict: TensorDictBase,
        target_params: TensorDictBase | None = None,
        next_value: torch.Tensor | None = None,
        **kwargs,
    ) -> torch.Tensor:
        """The base's ``value_estimate`` blended with the teacher (see class docstring)."""
        target = self.base.value_estimate(tensordict, target_params=target_params, next_value=next_value, **kwargs)
        return self.blend(tensordict, target)

    def forward(
        self,
        tensordict: TensorDictBase,
        *,
        params: TensorDictBase | None = None,
        target_params: TensorDictBase | None = None,
    ) -> TensorDictBase:
        """The base's ``forward`` with the blended ``value_target`` and advantage written back."""
        tensordict = self.base(tensordict, params=params, target_params=target_params)
        keys = self.base.tensor_keys
        target = tensordict.get(keys.value_target)
        value = target - tensordict.get(keys.advantage)
        blended = self.blend(tensordict, target)
        tensordict.set(keys.value_target, blended)
        tensordict.set(keys.advantage, blended - value)
        return tensordict

    def rewrap(self, base: ValueEstimatorBase) -> DistillationEstimator:
        """The same distillation state (tables, η, ρ, keys) around a new ``base`` estimator."""
        new = DistillationEstimator(
            base,
            self.automaton_q,
            float(self.rho),
            automaton_state_key=self.automaton_state_key,
            label_key=self.label_key,
            min_teacher_count=self.min_teacher_count,
        )
        new.eta.copy_(self.eta)
        new.train(self.training)
        return new

    def extra_repr(self) -> str:
        return (
            f"num_states={self.num_states}, alphabet_size={self.alphabet_size}, rho={float(self.rho)}, "
            f"automaton_state_key={self.automaton_state_key!r}, label_key={self.label_key!r}"
        )


class _DistillationLossMixin:
    """Installs (and re-installs after every ``make_value_estimator``) a DistillationEstimator."""

    _distillation: dict

    def _setup_distillation(
        self,
        automaton_q: AutomatonQ,
        rho: float,
        automaton_state_key: NestedKey,
        label_key: NestedKey,
        min_teacher_count: int,
    ) -> None:
        # Validate before any estimator exists so a bad argument fails at construction.
        if not isinstance(automaton_q, AutomatonQ):
            raise TypeError(f"automaton_q must be an AutomatonQ, got {type(automaton_q).__name__}")
        _check_rho(rho)
        self.__dict__["_distillation"] = {
            "automaton_q": automaton_q,
            "rho": rho,
            "automaton_state_key": unravel_key(automaton_state_key),
            "label_key": unravel_key(label_key),
            "min_teacher_count": min_teacher_count,
        }
        self._default_value_estimator()
        self._set_in_keys()

    def make_value_estimator(self, value_type=None, **hyperparams):
        """TorchRL's ``make_value_estimator``, with the result wrapped in the distillation blend.

        A :class:`DistillationEstimator` instance is installed as is; anything else (an enum,
        an estimator class or instance, or only hyper-parameters such as ``gamma``) builds the
        base estimator as the TorchRL loss would and wraps it, keeping η and the tables of the
        estimator it replaces.
        """
        previous = self.__dict__.get("_modules", {}).get("_value_estimator")
        if isinstance(value_type, DistillationEstimator):
            LossModule.make_value_estimator(self, value_type)
            return self
        if value_type is DistillationEstimator:
            raise TypeError(
                "value_type=DistillationEstimator cannot be built from hyper-parameters alone; pass the "
                "base estimator (enum, class or instance) and it is wrapped, or a DistillationEstimator instance"
            )
        super().make_value_estimator(value_type, **hyperparams)
        base = self._value_estimator
        if isinstance(base, DistillationEstimator):
            return self
        if isinstance(previous, DistillationEstimator):
            self._value_estimator = previous.rewrap(base)
        else:
            self._value_estimator = DistillationEstimator(base, **self._distillation)
        return self

    def _set_in_keys(self) -> None:
        super()._set_in_keys()
        config = self.__dict__.get("_distillation")
        if config is None:  # called from the TorchRL constructor, before the setup
            return
        keys = list(self._in_keys)
        for key in (config["automaton_state_key"], config["label_key"]):
            if key not in keys:
                keys.append(key)
        self._in_keys = keys


class DistillationDQNLoss(_DistillationLossMixin, DQNLoss):
    """``DQNLoss`` whose TD target is blended with the teacher's ``Q_avg`` (paper §4.3).

    Everything but the target is TorchRL's ``DQNLoss`` (``**dqn_kwargs`` are its arguments);
    the target comes from a :class:`DistillationEstimator` around the TD(0) estimator the loss
    builds, and is rebuilt around any later ``make_value_estimator(...)`` call.

    Example:
        >>> import torch
        >>> from tensordict import TensorDict
        >>> from torchrl.data import Categorical
        >>> from torchrl.modules import QValueActor
        >>> from torchrl_automaton.objectives import AutomatonQ, DistillationDQNLoss
        >>> aq = AutomatonQ(torch.tensor([[0.0, 2.0], [0.0, 0.0]]), torch.tensor([[0, 4], [0, 0]]))
        >>> net = QValueActor(torch.nn.Linear(3, 4), in_keys=["observation"], spec=Categorical(4))
        >>> loss = DistillationDQNLoss(net, aq, rho=1.0, action_space=Categorical(4))
        >>> _ = loss.make_value_estimator(gamma=0.9)    # re-wrapped, still distilling
        >>> batch = TensorDict({
        ...     "observation": torch.randn(3, 3), "action": torch.tensor([0, 1, 2]),
        ...     "automaton_state": torch.tensor([0, 0, 1]),
        ...     "next": {"observation": torch.randn(3, 3), "reward": torch.zeros(3, 1),
        ...              "done": torch.zeros(3, 1, dtype=torch.bool),
        ...              "terminated": torch.zeros(3, 1, dtype=torch.bool),
        ...              "label": torch.tensor([1, 1, 1])},
        ... }, batch_size=[3])
        >>> loss(batch)["loss"].backward()
        >>> loss.value_estimator.eta.tolist()
        [[0, 2], [0, 1]]
    """

    def __init__(
        self,
        value_network,
        automaton_q: AutomatonQ,
        rho: float,
        *,
        automaton_state_key: NestedKey = "automaton_state",
        label_key: NestedKey = ("next", "label"),
        min_teacher_count: int = 1,
        **dqn_kwargs,
    ) -> None:
        super().__init__(value_network, **dqn_kwargs)
        self._setup_distillation(automaton_q, rho, automaton_state_key, label_key, min_teacher_count)


class DistillationDDPGLoss(_DistillationLossMixin, DDPGLoss):
    """``DDPGLoss`` whose critic target is blended with the teacher's ``Q_avg`` (paper §4.3).

    The actor loss is TorchRL's; only the critic's TD target changes. ``**ddpg_kwargs`` are
    ``DDPGLoss``'s keyword arguments.

    Example:
        >>> import torch
        >>> from tensordict import TensorDict
        >>> from tensordict.nn import TensorDictModule
        >>> from torchrl.modules import ValueOperator
        >>> from torchrl_automaton.objectives import AutomatonQ, DistillationDDPGLoss
        >>> class Critic(torch.nn.Module):
        ...     def __init__(self):
        ...         super().__init__()
        ...         self.linear = torch.nn.Linear(4, 1)
        ...     def forward(self, obs, act):
        ...         return self.linear(torch.cat([obs, act], -1))
        >>> actor = TensorDictModule(torch.nn.Linear(2, 2), in_keys=["observation"], out_keys=["action"])
        >>> critic = ValueOperator(Critic(), in_keys=["observation", "action"])
        >>> aq = AutomatonQ(torch.tensor([[0.0, 1.5]]), torch.tensor([[0, 2]]))
        >>> loss = DistillationDDPGLoss(actor, critic, aq, rho=0.9)
        >>> batch = TensorDict({
        ...     "observation": torch.randn(4, 2), "action": torch.rand(4, 2),
        ...     "automaton_state": torch.zeros(4, dtype=torch.long),
        ...     "next": {"observation": torch.randn(4, 2), "reward": torch.zeros(4, 1),
        ...              "done": torch.zeros(4, 1, dtype=torch.bool),
        ...              "terminated": torch.zeros(4, 1, dtype=torch.bool),
        ...              "label": torch.tensor([1, 1, 0, 1])},
        ... }, batch_size=[4])
        >>> out = loss(batch)
        >>> out["target_value"][[0, 1, 3]].tolist()     # η was 0: pure teacher
        [1.5, 1.5, 1.5]
    """

    def __init__(
        self,
        actor_network,
        value_network,
        automaton_q: AutomatonQ,
        rho: float,
        *,
        automaton_state_key: NestedKey = "automaton_state",
        label_key: NestedKey = ("next", "label"),
        min_teacher_count: int = 1,
        **ddpg_kwargs,
    ) -> None:
        super().__init__(actor_network, value_network, **ddpg_kwargs)
        self._setup_distillation(automaton_q, rho, automaton_state_key, label_key, min_teacher_count)


class DistillationTD3Loss(_DistillationLossMixin, TD3Loss):
    """``TD3Loss`` whose clipped double-Q target is blended with the teacher's ``Q_avg``.

    ``TD3Loss.value_loss`` writes ``min(Q'₁, Q'₂)(s', ã')`` into the tensordict and then asks
    its estimator for ``r + γ·(1 − terminated)·min Q'``; that call is the hook, so both
    critics regress on ``β·Q_avg + (1 − β)·y``. The actor loss is TorchRL's.
    ``**td3_kwargs`` are ``TD3Loss``'s keyword arguments (``action_spec`` or ``bounds`` is
    required, as for ``TD3Loss``).

    Example:
        >>> import torch
        >>> from tensordict import TensorDict
        >>> from tensordict.nn import TensorDictModule
        >>> from torchrl.data import Bounded
        >>> from torchrl.modules import ValueOperator
        >>> from torchrl_automaton.objectives import AutomatonQ, DistillationTD3Loss
        >>> class Critic(torch.nn.Module):
        ...     def __init__(self):
        ...         super().__init__()
        ...         self.linear = torch.nn.Linear(4, 1)
        ...     def forward(self, obs, act):
        ...         return self.linear(torch.cat([obs, act], -1))
        >>> actor = TensorDictModule(torch.nn.Linear(2, 2), in_keys=["observation"], out_keys=["action"])
        >>> critic = ValueOperator(Critic(), in_keys=["observation", "action"])
        >>> aq = AutomatonQ(torch.tensor([[0.0, -1.0]]), torch.tensor([[0, 1]]))
        >>> loss = DistillationTD3Loss(actor, critic, aq, rho=0.5, action_spec=Bounded(-1.0, 1.0, shape=(2,)))
        >>> batch = TensorDict({
        ...     "observation": torch.randn(2, 2), "action": torch.rand(2, 2),
        ...     "automaton_state": torch.zeros(2, dtype=torch.long),
        ...     "next": {"observation": torch.randn(2, 2), "reward": torch.zeros(2, 1),
        ...              "done": torch.zeros(2, 1, dtype=torch.bool),
        ...              "terminated": torch.zeros(2, 1, dtype=torch.bool),
        ...              "label": torch.tensor([1, 1])},
        ... }, batch_size=[2])
        >>> loss(batch)["target_value"].tolist()
        [-1.0, -1.0]
    """

    def __init__(
        self,
        actor_network,
        qvalue_network,
        automaton_q: AutomatonQ,
        rho: float,
        *,
        automaton_state_key: NestedKey = "automaton_state",
        label_key: NestedKey = ("next", "label"),
        min_teacher_count: int = 1,
        **td3_kwargs,
    ) -> None:
        super().__init__(actor_network, qvalue_network, **td3_kwargs)
        self._setup_distillation(automaton_q, rho, automaton_state_key, label_key, min_teacher_count)


def init_table_from_automaton_q(
    table: torch.Tensor | torch.nn.Module,
    automaton_q: AutomatonQ,
    *,
    reduce: str = "mean",
) -> torch.Tensor:
    """Fill a tabular student ``Q[(position, ω), a]`` from ``Q_avg`` in place and return it.

    ``table`` is a float tensor (or parameter) ``[S, Q, A]`` (or any ``[..., Q, A]``), or a
    module holding it as ``.table`` (the trainers' ``TabularQ`` over ``(position, ω)``). Every ``Q[s, ω, a]`` is set to
    one number per ω: the count-weighted mean of ``Q_avg[ω, :]`` (``reduce="mean"``, the
    teacher's average value of being in ω) or the max over the σ the teacher saw
    (``reduce="max"``). States ω the teacher never visited are left unchanged. The student
    cannot tell positions or actions apart from an automaton-level table, so the initial
    values are equal across them; the point is the scale per ω.

    Example:
        >>> import torch
        >>> aq = AutomatonQ(torch.tensor([[1.0, 3.0], [0.0, 0.0]]), torch.tensor([[1, 3], [0, 0]]))
        >>> init_table_from_automaton_q(torch.zeros(2, 2, 1), aq)[:, :, 0].tolist()
        [[2.5, 0.0], [2.5, 0.0]]
    """
    if isinstance(table, torch.nn.Module):
        table = getattr(table, "table", None)
    if not isinstance(table, torch.Tensor) or not table.dtype.is_floating_point:
        raise TypeError("table must be a floating tensor [..., num_states, num_actions]")
    if table.ndim < 2 or table.shape[-2] != automaton_q.num_states:
        raise ValueError(
            f"table must have shape [..., {automaton_q.num_states}, num_actions], got {list(table.shape)}"
        )
    counts, q_avg = automaton_q.counts.to(torch.float64), automaton_q.q_avg.to(torch.float64)
    seen = counts.sum(-1) > 0
    if reduce == "mean":
        per_state = (q_avg * counts).sum(-1) / counts.sum(-1).clamp_min(1)
    elif reduce == "max":
        per_state = torch.where(counts > 0, q_avg, -torch.inf).max(-1).values
    else:
        raise ValueError(f"reduce must be 'mean' or 'max', got {reduce!r}")
    with torch.no_grad():
        values = per_state.to(table.dtype).to(table.device)
        mask = seen.to(table.device)
        table[..., mask, :] = values[mask].unsqueeze(-1).expand(*table.shape[:-2], int(mask.sum()), table.shape[-1])
    return table

