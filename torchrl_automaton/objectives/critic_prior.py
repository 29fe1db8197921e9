"""A prior from the teacher for network students: DDPG/TD3 critic then actor, DQN Q-network.

Paper §4.3: "the student's Q-table or network is initialized with prior knowledge". A tabular
student starts from ``Q_avg`` (:func:`~torchrl_automaton.objectives.init_table_from_automaton_q`);
an actor-critic student has no table, and a constant per automaton state would give its actor
no gradient at all (``∂Q/∂a = 0`` everywhere). What the teacher knows beyond ``Q_avg`` is its
own table over the surrogate's abstract states and actions, ``Q_T(ŝ, ω, â)``.

:func:`fit_critic_prior` regresses the student's critic(s) ``Q(s, ω, a)`` onto the teacher's
table lifted through the abstractions, ``Q_T(φ_s(s), ω, φ_a(a))`` (or onto its state values
``V_T(φ_s(s), ω)``, :func:`teacher_state_values`, when no action abstraction is given), for the
states ``s`` of the offline dataset (the data ``φ_s`` and the surrogate were built from; every
abstract state weighs the same), every automaton state ω and uniform random actions, then
copies the result into the target critics. :func:`fit_actor_prior` then ascends the actor on
that critic, so that the student starts by acting as the lifted teacher would rather than
standing still where the critic's fit is flat; :func:`clone_teacher_policy` instead regresses
the actor onto the teacher's greedy moves, so that it starts by executing the teacher. Measured
on continuous Dungeon Quest in ``docs/training.md``. :func:`fit_q_prior` is the discrete-action counterpart for a DQN
network: every action's output regressed onto the lifted table at once.
"""

from __future__ import annotations

from typing import Callable

import torch
from tensordict import TensorDict
from torchrl.data import Bounded
from torchrl.objectives import DDPGLoss, DQNLoss, TD3Loss

__all__ = ["clone_teacher_policy", "fit_actor_prior", "fit_critic_prior", "fit_q_prior", "q_prior_agreement",
           "teacher_state_values"]


def teacher_state_values(table: torch.Tensor | torch.nn.Module) -> torch.Tensor:
    """``V_T[ŝ, ω] = max_a Q_T[ŝ, ω, a]`` of a tabular teacher: float ``[S, Q]``.

    ``table`` is the teacher's ``[S, Q, A]`` tensor or a module holding it as ``.table`` (the
    trainers' ``TabularQ``).

    Example:
        >>> import torch
        >>> teacher_state_values(torch.tensor([[[0.0, 1.0]], [[3.0, 2.0]]])).tolist()
        [[1.0], [3.0]]
    """
    if isinstance(table, torch.nn.Module):
        table = getattr(table, "table", None)
    if not isinstance(table, torch.Tensor) or not table.dtype.is_floating_point or table.ndim != 3:
        raise TypeError("table must be a floating tensor [num_abstract_states, num_automaton_states, num_actions] "
                        "(or a module holding it as .table)")
    return table.detach().max(-1).values


def balanced_sampler(abstract_state: torch.Tensor):
    """``draw(n, generator)``: n row indices, each from an abstract state chosen uniformly
    among those present in ``abstract_state`` (long ``[N]``), then uniformly within it.

    Example:
        >>> draw = balanced_sampler(torch.tensor([0, 0, 0, 0, 0, 0, 0, 3]))
        >>> rows = draw(10_000, torch.Generator().manual_seed(0))
        >>> 0.45 < (rows == 7).float().mean().item() < 0.55      # the lone state of cell 3
        True
    """
    cells, inverse, per_cell = torch.unique(abstract_state, return_inverse=True, return_counts=True)
    by_cell = torch.argsort(inverse, stable=True)
    first = torch.cumsum(per_cell, 0) - per_cell

    def draw(n: int, generator: torch.Generator) -> torch.Tensor:
        cell = torch.randint(0, len(cells), (n,), generator=generator)
        within = (torch.rand(n, generator=generator) * per_cell[cell]).long().clamp_max(per_cell[cell] - 1)
        return by_cell[first[cell] + within]

    return draw


def _critics(loss) -> tuple[torch.nn.Module, list, object, object]:
    """The critic module, its parameter sets (one per critic), and the online/target params."""
    if isinstance(loss, TD3Loss):
        params, target = loss.qvalue_network_params, loss.target_qvalue_network_params
        return loss.qvalue_network, [params[i] for i in range(params.shape[0])], params, target
    if isinstance(loss, DDPGLoss):
        params, target = loss.value_network_params, loss.target_value_network_params
        return loss.value_network, [params], params, target
    raise TypeError(f"loss must be a TorchRL DDPGLoss or TD3Loss (or a subclass), got {type(loss).__name__}")


def _copy_into(target, online) -> None:
    """Copy the fitted parameters into the target network's, so both start alike."""
    with torch.no_grad():
        for source, copy in zip(online.values(True, True), target.values(True, True)):
            copy.copy_(source)


def _check_states(observation, abstract_state, num_abstract_states: int | None = None) -> None:
    if not isinstance(observation, torch.Tensor) or not observation.is_floating_point() or observation.ndim != 2:
        raise TypeError(f"observation must be a float tensor [N, d], got {getattr(observation, 'shape', observation)}")
    if not isinstance(abstract_state, torch.Tensor) or abstract_state.is_floating_point() or \
            abstract_state.dtype == torch.bool or abstract_state.shape != observation.shape[:1]:
        raise TypeError(f"abstract_state must be an integer tensor [N] = [{observation.shape[0]}], got "
                        f"{getattr(abstract_state, 'dtype', type(abstract_state).__name__)} "
                        f"{list(getattr(abstract_state, 'shape', []))}")
    if observation.shape[0] == 0:
        raise ValueError("observation must hold at least one state")
    low, high = (int(v) for v in abstract_state.aminmax())
    if low < 0 or (num_abstract_states is not None and high >= num_abstract_states):
        bound = "∞" if num_abstract_states is None else num_abstract_states
        raise ValueError(f"abstract_state must lie in [0, {bound}), got values in [{low}, {high}]")


def _check_teacher_table(teacher_table) -> None:
    if not isinstance(teacher_table, torch.Tensor) or not teacher_table.is_floating_point() or teacher_table.ndim != 3:
        raise TypeError("teacher_table must be a float tensor [num_abstract_states, num_automaton_states, "
                        f"num_abstract_actions], got {getattr(teacher_table, 'shape', type(teacher_table).__name__)}")


def _check_regression(steps, batch_size) -> None:
    for name, value in (("steps", steps), ("batch_size", batch_size)):
        if isinstance(value, bool) or not isinstance(value, int) or value < 1:
            raise ValueError(f"{name} must be an int >= 1, got {value!r}")


def _is_index(value, shape: tuple[int, ...], bound: int) -> bool:
    """Whether ``value`` is an integer tensor of ``shape`` with every entry in ``[0, bound)``."""
    return (isinstance(value, torch.Tensor) and value.shape == shape and not value.is_floating_point()
            and value.dtype != torch.bool and not bool((value < 0).any()) and not bool((value >= bound).any()))


def _state_batches(observation, abstract_state, num_automaton_states: int, batch_size: int, steps: int, seed: int,
                   observation_key: str, onehot_key: str):
    """``steps`` times ``(rows, omega, batch, generator)``: dataset rows balanced over abstract
    states, uniform ω, their ``{observation, one-hot ω}`` TensorDict, and the seeded generator that
    drew them (a caller drawing more, e.g. actions, goes on with it)."""
    onehot = torch.eye(num_automaton_states)
    generator = torch.Generator().manual_seed(seed)
    draw_rows = balanced_sampler(abstract_state)
    for _ in range(steps):
        rows = draw_rows(batch_size, generator)
        omega = torch.randint(0, num_automaton_states, (batch_size,), generator=generator)
        yield rows, omega, TensorDict({observation_key: observation[rows], onehot_key: onehot[omega]},
                                      [batch_size]), generator


def _check_reads(module, keys: set[str], what: str) -> None:
    missing = keys - {k if isinstance(k, str) else k[-1] for k in module.in_keys}
    if missing:
        raise ValueError(f"the {what} reads {list(module.in_keys)}, not {sorted(missing)}: set the *_key arguments")


def fit_critic_prior(
    loss: DDPGLoss | TD3Loss,
    observation: torch.Tensor,
    abstract_state: torch.Tensor,
    teacher_values: torch.Tensor,
    action_spec: Bounded,
    *,
    action_abstraction: Callable[[torch.Tensor], torch.Tensor] | None = None,
    steps: int = 3000,
    batch_size: int = 256,
    lr: float = 1e-3,
    seed: int = 0,
    observation_key: str = "observation",
    onehot_key: str = "automaton_onehot",
    action_key: str = "action",
) -> float:
    """Fit the critic(s) of ``loss`` to the teacher's lifted values; returns the final MSE.

    Args:
        loss: the student's ``DDPGLoss``/``TD3Loss`` (or a ``Distillation*Loss``); every critic
            (TD3's two) is fitted with Adam, then copied into the target critics.
        observation: float ``[N, d]``, the student observations of N dataset states.
        abstract_state: long ``[N]``, ``φ_s`` of the same states, indices into ``teacher_values``.
        teacher_values: the teacher's table, float ``[S, Q, A]``, fitted as
            ``Q_T(φ_s(s), ω, φ_a(a))`` (needs ``action_abstraction``); or its state values,
            float ``[S, Q]`` (:func:`teacher_state_values`), the same for every action. ``Q`` is
            the number of automaton states, the width of the critic's one-hot input.
        action_spec: the student's ``Bounded`` action spec; uniform random actions in its box
            are paired with the states.
        action_abstraction: ``φ_a``, student actions ``[n, *action_shape]`` → long ``[n]`` in
            ``[0, A)``, e.g. the surrogate's ``PrototypeActions``; with a ``[S, Q, A]`` table only.
        steps, batch_size, lr, seed: the regression (a seeded generator draws every batch).
            Each batch draws abstract states uniformly among those present, then a state within
            each: every cell weighs the same in the fit, however unevenly the dataset covers them.
        observation_key, onehot_key, action_key: the critic's input entries.

    Example:
        >>> import torch
        >>> from torchrl.data import Bounded
        >>> from torchrl.modules import MLP, TanhModule, ValueOperator
        >>> from tensordict.nn import TensorDictModule, TensorDictSequential
        >>> from torchrl.objectives import TD3Loss
        >>> class Cat(torch.nn.Module):
        ...     def __init__(self, out):
        ...         super().__init__(); self.mlp = MLP(out_features=out, num_cells=[32])
        ...     def forward(self, *xs):
        ...         return self.mlp(torch.cat(xs, -1))
        >>> _ = torch.manual_seed(0)
        >>> spec = Bounded(-1.0, 1.0, shape=(2,))
        >>> actor = TensorDictSequential(TensorDictModule(Cat(2), ["observation", "automaton_onehot"], ["param"]),
        ...                              TanhModule(["param"], ["action"], spec=spec))
        >>> critic = ValueOperator(Cat(1), in_keys=["observation", "automaton_onehot", "action"])
        >>> fake = TensorDict({"observation": torch.zeros(1, 2), "automaton_onehot": torch.zeros(1, 3)}, [1])
        >>> _ = critic(actor(fake))
        >>> loss = TD3Loss(actor, critic, action_spec=spec)
        >>> values = torch.tensor([[0.0, 1.0, 0.5], [0.2, 0.0, 0.0]])   # 2 abstract states × 3 ω
        >>> observation = torch.tensor([[0.1, 0.1], [0.9, 0.9], [0.8, 0.9], [0.2, 0.1]])
        >>> cells = torch.tensor([0, 1, 1, 0])                               # φ_s of those states
        >>> fit_critic_prior(loss, observation, cells, values, spec, steps=1000) < 0.01
        True
        >>> # a table over 2 abstract actions: the sign of the first action coordinate
        >>> table = torch.stack([values, -values], -1)                      # [2, 3, 2]
        >>> sign = lambda a: (a[:, 0] > 0).long()
        >>> fit_critic_prior(loss, observation, cells, table, spec, action_abstraction=sign, steps=1000) < 0.05
        True
    """
    critic, parameter_sets, params, target = _critics(loss)
    if not isinstance(teacher_values, torch.Tensor) or not teacher_values.is_floating_point() or \
            teacher_values.ndim not in (2, 3):
        raise TypeError("teacher_values must be a float tensor [num_abstract_states, num_automaton_states] "
                        "or [num_abstract_states, num_automaton_states, num_abstract_actions]")
    if (teacher_values.ndim == 3) != (action_abstraction is not None):
        raise ValueError("a [S, Q, A] teacher table needs action_abstraction (φ_a: actions → [0, A)), and [S, Q] "
                         f"state values take none; got a {teacher_values.ndim}-D tensor and action_abstraction="
                         f"{'None' if action_abstraction is None else type(action_abstraction).__name__}")
    _check_states(observation, abstract_state, teacher_values.shape[0])
    _check_regression(steps, batch_size)
    if not isinstance(action_spec, Bounded):
        raise TypeError(f"action_spec must be a Bounded (continuous) spec, got {type(action_spec).__name__}")
    low_action, high_action = action_spec.space.low.float(), action_spec.space.high.float()
    _check_reads(critic, {observation_key, onehot_key, action_key}, "critic")

    if action_abstraction is not None:  # probed before any step, on its own generator: the fit's draws stay put
        probe = low_action + (high_action - low_action) * torch.rand(
            batch_size, *low_action.shape, generator=torch.Generator().manual_seed(seed))
        probe = action_abstraction(probe)
        if not _is_index(probe, (batch_size,), teacher_values.shape[2]):
            shown = (f"{probe.dtype} {list(probe.shape)} with values {probe.unique()[:8].tolist()}"
                     if isinstance(probe, torch.Tensor) else type(probe).__name__)
            raise ValueError(f"action_abstraction must map [n, *action_shape] actions to integer indices [n] "
                             f"in [0, {teacher_values.shape[2]}), got {shown} for n = {batch_size} uniform actions")

    optimizer = torch.optim.Adam(list(params.values(True, True)), lr=lr)
    out_key = critic.out_keys[0]
    for rows, omega, batch, generator in _state_batches(observation, abstract_state, teacher_values.shape[1],
                                                         batch_size, steps, seed, observation_key, onehot_key):
        action = low_action + (high_action - low_action) * torch.rand(batch_size, *low_action.shape,
                                                                      generator=generator)
        batch.set(action_key, action)
        cells = abstract_state[rows]
        if action_abstraction is None:
            goal = teacher_values[cells, omega]
        else:
            goal = teacher_values[cells, omega, action_abstraction(action)]
        goal = goal.unsqueeze(-1)
        error = 0.0
        for weights in parameter_sets:
            with weights.to_module(critic):
                error = error + (critic(batch.clone()).get(out_key) - goal).pow(2).mean()
        optimizer.zero_grad()
        error.backward()
        optimizer.step()
    _copy_into(target, params)
    return float(error.detach()) / len(parameter_sets)


def fit_actor_prior(
    loss: DDPGLoss | TD3Loss,
    observation: torch.Tensor,
    abstract_state: torch.Tensor,
    num_automaton_states: int,
    *,
    steps: int = 2000,
    batch_size: int = 256,
    lr: float = 1e-3,
    seed: int = 0,
    observation_key: str = "observation",
    onehot_key: str = "automaton_onehot",
) -> float:
    """Ascend the actor of ``loss`` on its (first) critic; returns the final batch's mean ``Q``.

    Run after :func:`fit_critic_prior`: the actor then starts greedy with respect to the
    teacher's lifted values, ``π(s, ω) ≈ argmax_a Q_T(φ_s(s), ω, φ_a(a))``. The critic is left
    alone; the result is copied into the target actor (TD3's delayed one).

    Args:
        loss: the student's ``DDPGLoss``/``TD3Loss`` (or a ``Distillation*Loss``).
        observation, abstract_state: the dataset states, as for :func:`fit_critic_prior`
            (the cells only balance the draws here).
        num_automaton_states: ``Q``, the width of the one-hot input; every ω is drawn uniformly.
        steps, batch_size, lr, seed: Adam on ``−Q(s, ω, π(s, ω))``.
        observation_key, onehot_key: the actor's input entries.

    Example:
        >>> import torch
        >>> from torchrl.data import Bounded
        >>> from torchrl.modules import MLP, TanhModule, ValueOperator
        >>> from tensordict.nn import TensorDictModule, TensorDictSequential
        >>> from torchrl.objectives import DDPGLoss
        >>> class Cat(torch.nn.Module):
        ...     def __init__(self, out):
        ...         super().__init__(); self.mlp = MLP(out_features=out, num_cells=[32])
        ...     def forward(self, *xs):
        ...         return self.mlp(torch.cat(xs, -1))
        >>> _ = torch.manual_seed(0)
        >>> spec = Bounded(-1.0, 1.0, shape=(1,))
        >>> actor = TensorDictSequential(TensorDictModule(Cat(1), ["observation", "automaton_onehot"], ["param"]),
        ...                              TanhModule(["param"], ["action"], spec=spec))
        >>> critic = ValueOperator(Cat(1), in_keys=["observation", "automaton_onehot", "action"])
        >>> fake = TensorDict({"observation": torch.zeros(1, 2), "automaton_onehot": torch.zeros(1, 2)}, [1])
        >>> _ = critic(actor(fake))
        >>> loss = DDPGLoss(actor, critic)
        >>> observation, cells = torch.rand(8, 2), torch.zeros(8, dtype=torch.long)
        >>> table = torch.tensor([[[0.0, 1.0], [1.0, 0.0]]])      # 1 cell, ω=0 wants a > 0, ω=1 a < 0
        >>> sign = lambda a: (a[:, 0] > 0).long()
        >>> _ = fit_critic_prior(loss, observation, cells, table, spec, action_abstraction=sign, steps=1500)
        >>> _ = fit_actor_prior(loss, observation, cells, 2, steps=300)
        >>> probe = TensorDict({"observation": observation[:1].expand(2, 2),
        ...                     "automaton_onehot": torch.eye(2)}, [2])
        >>> with loss.actor_network_params.to_module(loss.actor_network):
        ...     act = loss.actor_network(probe)["action"].squeeze(-1)
        >>> bool(act[0] > 0.5) and bool(act[1] < -0.5)
        True
    """
    critic, parameter_sets, _, _ = _critics(loss)
    actor = loss.actor_network
    if isinstance(num_automaton_states, bool) or not isinstance(num_automaton_states, int) or \
            num_automaton_states < 1:
        raise ValueError(f"num_automaton_states must be an int >= 1, got {num_automaton_states!r}")
    _check_states(observation, abstract_state)
    _check_regression(steps, batch_size)
    _check_reads(actor, {observation_key, onehot_key}, "actor")

    params, target = loss.actor_network_params, getattr(loss, "target_actor_network_params", None)
    optimizer = torch.optim.Adam(list(params.values(True, True)), lr=lr)
    out_key = critic.out_keys[0]
    critic_weights = parameter_sets[0].detach()  # the gradient reaches the actor through the action only
    for _, _, batch, _ in _state_batches(observation, abstract_state, num_automaton_states, batch_size, steps, seed,
                                         observation_key, onehot_key):
        with params.to_module(actor):
            batch = actor(batch)
        with critic_weights.to_module(critic):
            value = critic(batch).get(out_key).mean()
        optimizer.zero_grad()
        (-value).backward()
        optimizer.step()
    if target is not None:
        _copy_into(target, params)
    return float(value.detach())


def clone_teacher_policy(
    loss: DDPGLoss | TD3Loss,
    observation: torch.Tensor,
    abstract_state: torch.Tensor,
    teacher_table: torch.Tensor,
    prototypes: torch.Tensor,
    *,
    steps: int = 3000,
    batch_size: int = 256,
    lr: float = 1e-3,
    seed: int = 0,
    observation_key: str = "observation",
    onehot_key: str = "automaton_onehot",
    action_key: str = "action",
) -> float:
    """Regress the actor of ``loss`` onto the teacher's greedy actions; returns the final MSE.

    The alternative to :func:`fit_actor_prior`: the actor starts by *executing* the teacher's
    policy, ``π(s, ω) ≈ prototypes[argmax_â Q_T(φ_s(s), ω, â)]``, rather than by ascending a
    critic whose fit is noisier than the teacher's value differences inside an automaton state
    (on continuous Dungeon Quest they are about 0.01 per cell, the critic's fit error about 0.04;
    ``docs/training.md``). Each batch draws dataset states balanced over abstract states and ω
    uniformly, as the critic's fit does; the result is copied into the target actor.

    Args:
        loss: the student's ``DDPGLoss``/``TD3Loss`` (or a ``Distillation*Loss``).
        observation, abstract_state: the dataset states, as for :func:`fit_critic_prior`.
        teacher_table: the teacher's float ``[S, Q, A]`` table.
        prototypes: float ``[A, *action_shape]``, the student action of each abstract action
            (``PrototypeActions.prototypes``); it must lie in the actor's action box.
        steps, batch_size, lr, seed: Adam on the MSE between ``π(s, ω)`` and the teacher's action.
        observation_key, onehot_key, action_key: the actor's input and output entries.

    Example:
        >>> import torch
        >>> from torchrl.data import Bounded
        >>> from torchrl.modules import MLP, TanhModule, ValueOperator
        >>> from tensordict.nn import TensorDictModule, TensorDictSequential
        >>> from torchrl.objectives import TD3Loss
        >>> class Cat(torch.nn.Module):
        ...     def __init__(self, out):
        ...         super().__init__(); self.mlp = MLP(out_features=out, num_cells=[32])
        ...     def forward(self, *xs):
        ...         return self.mlp(torch.cat(xs, -1))
        >>> _ = torch.manual_seed(0)
        >>> spec = Bounded(-1.0, 1.0, shape=(2,))
        >>> actor = TensorDictSequential(TensorDictModule(Cat(2), ["observation", "automaton_onehot"], ["param"]),
        ...                              TanhModule(["param"], ["action"], spec=spec))
        >>> critic = ValueOperator(Cat(1), in_keys=["observation", "automaton_onehot", "action"])
        >>> fake = TensorDict({"observation": torch.zeros(1, 2), "automaton_onehot": torch.zeros(1, 2)}, [1])
        >>> _ = critic(actor(fake))
        >>> loss = TD3Loss(actor, critic, action_spec=spec)
        >>> table = torch.tensor([[[0.0, 1.0], [1.0, 0.0]]])     # 1 cell; ω=0 prefers action 1, ω=1 action 0
        >>> prototypes = torch.tensor([[-0.8, 0.0], [0.8, 0.0]])  # action 0 goes left, 1 right
        >>> observation, cells = torch.rand(8, 2), torch.zeros(8, dtype=torch.long)
        >>> clone_teacher_policy(loss, observation, cells, table, prototypes, steps=300) < 0.01
        True
        >>> probe = TensorDict({"observation": observation[:2], "automaton_onehot": torch.eye(2)}, [2])
        >>> with loss.actor_network_params.to_module(loss.actor_network):
        ...     loss.actor_network(probe)["action"][:, 0].sign().tolist()
        [1.0, -1.0]
    """
    _critics(loss)  # the same losses as fit_critic_prior
    actor = loss.actor_network
    _check_teacher_table(teacher_table)
    if not isinstance(prototypes, torch.Tensor) or not prototypes.is_floating_point():
        raise TypeError(f"prototypes must be a float tensor [{teacher_table.shape[2]}, *action_shape], got "
                        f"{getattr(prototypes, 'dtype', type(prototypes).__name__)}")
    if prototypes.ndim < 2 or prototypes.shape[0] != teacher_table.shape[2] or \
            not bool(torch.isfinite(prototypes).all()):
        raise ValueError(f"prototypes must be a finite float tensor [{teacher_table.shape[2]}, *action_shape] (one "
                         f"student action per abstract action of teacher_table), got "
                         f"{getattr(prototypes, 'shape', type(prototypes).__name__)}")
    _check_states(observation, abstract_state, teacher_table.shape[0])
    _check_regression(steps, batch_size)
    _check_reads(actor, {observation_key, onehot_key}, "actor")
    greedy = teacher_table.detach().argmax(-1)  # [S, Q]
    params, target = loss.actor_network_params, getattr(loss, "target_actor_network_params", None)
    optimizer = torch.optim.Adam(list(params.values(True, True)), lr=lr)
    for rows, omega, batch, _ in _state_batches(observation, abstract_state, teacher_table.shape[1], batch_size,
                                                steps, seed, observation_key, onehot_key):
        with params.to_module(actor):
            action = actor(batch).get(action_key)
        if action.shape[1:] != prototypes.shape[1:]:
            raise ValueError(f"the actor's {action_key!r} has shape {list(action.shape[1:])} per state, the "
                             f"prototypes {list(prototypes.shape[1:])}")
        error = (action - prototypes[greedy[abstract_state[rows], omega]]).pow(2).mean()
        optimizer.zero_grad()
        error.backward()
        optimizer.step()
    if target is not None:
        _copy_into(target, params)
    return float(error.detach())


def fit_q_prior(
    loss: DQNLoss,
    observation: torch.Tensor,
    abstract_state: torch.Tensor,
    teacher_table: torch.Tensor,
    *,
    action_abstraction: Callable[[torch.Tensor], torch.Tensor] | None = None,
    steps: int = 3000,
    batch_size: int = 256,
    lr: float = 1e-3,
    seed: int = 0,
    observation_key: str = "observation",
    onehot_key: str = "automaton_onehot",
    action_value_key: str = "action_value",
) -> float:
    """Fit the Q-network of a ``DQNLoss`` to the teacher's lifted table; returns the final MSE.

    The discrete-action counterpart of :func:`fit_critic_prior`: every output
    ``Q(s, ω, a)`` of the network is regressed onto ``Q_T(φ_s(s), ω, φ_a(a))`` for the dataset
    states, every automaton state ω (drawn uniformly) and every action at once; the result is
    copied into the target network (with ``delay_value=False`` TorchRL's target parameters are
    the online ones, and the copy changes nothing).

    Args:
        loss: the student's ``DQNLoss`` (or a ``DistillationDQNLoss``) over a network, not a table
            (a tabular student starts from ``Q_avg``: ``init_table_from_automaton_q``).
        observation, abstract_state: the dataset states, as for :func:`fit_critic_prior`.
        teacher_table: the teacher's float ``[S, Q, A_T]`` table.
        action_abstraction: ``φ_a``, the student's action indices ``[A]`` (long) → teacher actions
            ``[A]`` in ``[0, A_T)``; ``None`` when both act alike (``A = A_T``).
        steps, batch_size, lr, seed: Adam on the MSE; each batch is balanced over abstract states.
        observation_key, onehot_key, action_value_key: the network's input and output entries.

    Example:
        >>> import torch
        >>> from tensordict.nn import TensorDictModule, TensorDictSequential
        >>> from torchrl.modules import MLP, QValueModule
        >>> from torchrl.data import Categorical
        >>> class Cat(torch.nn.Module):
        ...     def __init__(self, out):
        ...         super().__init__(); self.mlp = MLP(out_features=out, num_cells=[32])
        ...     def forward(self, *xs):
        ...         return self.mlp(torch.cat(xs, -1))
        >>> _ = torch.manual_seed(0)
        >>> value = TensorDictModule(Cat(2), ["observation", "automaton_onehot"], ["action_value"])
        >>> policy = TensorDictSequential(value, QValueModule(spec=Categorical(2)))
        >>> _ = policy(TensorDict({"observation": torch.zeros(1, 2), "automaton_onehot": torch.zeros(1, 2)}, [1]))
        >>> loss = DQNLoss(policy, action_space=Categorical(2), delay_value=True)
        >>> table = torch.tensor([[[1.0, 0.0], [0.0, 1.0]]])      # 1 cell; ω=0 prefers action 0, ω=1 action 1
        >>> observation, cells = torch.rand(8, 2), torch.zeros(8, dtype=torch.long)
        >>> fit_q_prior(loss, observation, cells, table, steps=500) < 0.01
        True
        >>> probe = TensorDict({"observation": observation[:2], "automaton_onehot": torch.eye(2)}, [2])
        >>> with loss.value_network_params.to_module(loss.value_network):
        ...     loss.value_network(probe)["action"].tolist()
        [0, 1]
    """
    if not isinstance(loss, DQNLoss):
        raise TypeError(f"loss must be a TorchRL DQNLoss (or a subclass), got {type(loss).__name__}")
    _check_teacher_table(teacher_table)
    _check_states(observation, abstract_state, teacher_table.shape[0])
    _check_regression(steps, batch_size)
    network = loss.value_network
    if any(getattr(module, "table", None) is not None for module in network.modules()):
        raise ValueError("fit_q_prior fits a Q-network; a tabular student starts from Q_avg "
                         "(init_table_from_automaton_q)")
    _check_reads(network, {observation_key, onehot_key}, "Q-network")
    params, target = loss.value_network_params, getattr(loss, "target_value_network_params", None)
    num_automaton_states = teacher_table.shape[1]
    onehot = torch.eye(num_automaton_states)
    probe = TensorDict({observation_key: observation[:1], onehot_key: onehot[:1]}, [1])
    try:
        with params.to_module(network), torch.no_grad():
            num_actions = network(probe).get(action_value_key).shape[-1]
    except RuntimeError as err:  # most likely a one-hot width the network was not built for
        raise ValueError(f"the Q-network refused observation {list(observation.shape[1:])} ⊕ one-hot of width "
                         f"{num_automaton_states} (teacher_table's automaton states): {err}") from err
    lifted = teacher_table[:, :, _teacher_columns(num_actions, teacher_table.shape[2], action_abstraction)]  # [S, Q, A]

    optimizer = torch.optim.Adam(list(params.values(True, True)), lr=lr)
    for rows, omega, batch, _ in _state_batches(observation, abstract_state, num_automaton_states, batch_size, steps,
                                                seed, observation_key, onehot_key):
        with params.to_module(network):
            values = network(batch).get(action_value_key)
        error = (values - lifted[abstract_state[rows], omega]).pow(2).mean()
        optimizer.zero_grad()
        error.backward()
        optimizer.step()
    if target is not None:
        _copy_into(target, params)
    return float(error.detach())


@torch.no_grad()
def q_prior_agreement(
    loss: DQNLoss,
    observation: torch.Tensor,
    abstract_state: torch.Tensor,
    teacher_table: torch.Tensor,
    *,
    action_abstraction: Callable[[torch.Tensor], torch.Tensor] | None = None,
    tolerance: float = 1e-6,
    observation_key: str = "observation",
    onehot_key: str = "automaton_onehot",
    action_value_key: str = "action_value",
) -> float:
    """The share of (dataset state, ω) pairs where the Q-network's greedy action is one of the
    lifted teacher's (within ``tolerance`` of its best): whether a fit such as
    :func:`fit_q_prior`'s acts as the teacher does, which a small MSE does not say when the
    teacher's action gaps are a step's discount apart. Arguments as :func:`fit_q_prior`'s.

    Example:
        >>> import torch
        >>> from tensordict.nn import TensorDictModule, TensorDictSequential
        >>> from torchrl.modules import QValueModule
        >>> from torchrl.data import Categorical
        >>> class Fixed(torch.nn.Module):          # action 0 everywhere
        ...     def forward(self, observation, onehot):
        ...         return torch.tensor([1.0, 0.0]).expand(*observation.shape[:-1], 2)
        >>> value = TensorDictModule(Fixed(), ["observation", "automaton_onehot"], ["action_value"])
        >>> loss = DQNLoss(TensorDictSequential(value, QValueModule(spec=Categorical(2))),
        ...                action_space=Categorical(2), delay_value=False)
        >>> table = torch.tensor([[[1.0, 0.0], [0.0, 1.0]]])      # ω=0 prefers action 0, ω=1 action 1
        >>> q_prior_agreement(loss, torch.rand(4, 2), torch.zeros(4, dtype=torch.long), table)
        0.5
    """
    _check_teacher_table(teacher_table)
    _check_states(observation, abstract_state, teacher_table.shape[0])
    states, first = _unique_rows(observation)
    cells = abstract_state[first]
    num_automaton_states = teacher_table.shape[1]
    omega = torch.arange(num_automaton_states).repeat(states.shape[0])
    rows = torch.arange(states.shape[0]).repeat_interleave(num_automaton_states)
    batch = TensorDict({observation_key: states[rows], onehot_key: torch.eye(num_automaton_states)[omega]},
                       [rows.shape[0]])
    with loss.value_network_params.to_module(loss.value_network):
        values = loss.value_network(batch).get(action_value_key)
    lifted = teacher_table[cells[rows], omega][:, _teacher_columns(values.shape[-1], teacher_table.shape[2],
                                                                    action_abstraction)]
    chosen = lifted.gather(-1, values.argmax(-1, keepdim=True)).squeeze(-1)
    return float((chosen >= lifted.max(-1).values - tolerance).float().mean())


def _teacher_columns(num_actions: int, num_teacher_actions: int,
                     action_abstraction: Callable[[torch.Tensor], torch.Tensor] | None) -> torch.Tensor:
    """The teacher action of each of the student's ``num_actions`` (φ_a, checked), long ``[A]``."""
    actions = torch.arange(num_actions)
    if action_abstraction is None:
        if num_actions != num_teacher_actions:
            raise ValueError(f"the student has {num_actions} actions and teacher_table {num_teacher_actions}: pass "
                             "action_abstraction (student action indices → teacher action indices)")
        return actions
    try:
        columns = action_abstraction(actions)
    except ValueError as err:
        raise ValueError(f"action_abstraction refused the student's action indices 0..{num_actions - 1}: "
                         f"{err}") from err
    if not _is_index(columns, (num_actions,), num_teacher_actions):
        raise ValueError(f"the student's {num_actions} actions must map to teacher actions in "
                         f"[0, {num_teacher_actions}), got "
                         f"{columns.tolist() if isinstance(columns, torch.Tensor) else type(columns).__name__}")
    return columns


def _unique_rows(observation: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """The distinct rows of ``observation`` and, for each, the index of a row holding it."""
    states, inverse = torch.unique(observation, dim=0, return_inverse=True)
    first = torch.full((states.shape[0],), observation.shape[0], dtype=torch.long)
    first.scatter_reduce_(0, inverse, torch.arange(observation.shape[0]), reduce="amin")
    return states, first
