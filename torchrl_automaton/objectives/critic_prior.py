"""A critic prior from the teacher for actor-critic students (DDPG, TD3).

Paper §4.3: "the student's Q-table or network is initialized with prior knowledge". A tabular
student starts from ``Q_avg`` (:func:`~torchrl_automaton.objectives.init_table_from_automaton_q`);
an actor-critic student has no table, and a constant per automaton state would give its actor
no gradient at all (``∂Q/∂a = 0`` everywhere). What the teacher knows beyond ``Q_avg`` is where
in the surrogate each automaton state is worth the most: its state values
``V_T(ŝ, ω) = max_â Q_T(ŝ, ω, â)`` over the abstract states ``ŝ = φ_s(s)``.

:func:`fit_critic_prior` regresses the student's critic(s) ``Q(s, ω, a)`` onto
``V_T(φ_s(s), ω)`` for the states ``s`` of the offline dataset (the data ``φ_s`` and the
surrogate were built from; every abstract state weighs the same), every automaton state ω and
uniform random actions, then copies
the result into the target critics. The network's smooth fit of the piecewise-constant
``V_T`` slopes towards the cells where the teacher's next subgoal lies, and the first TD updates
(``r + γ·Q(s', π(s'))`` with ``s'`` depending on the action) make it action-dependent, which is
what the actor's gradient needs. Measured on continuous Dungeon Quest in ``docs/training.md``.
"""

from __future__ import annotations

import torch
from tensordict import TensorDict
from torchrl.data import Bounded
from torchrl.objectives import DDPGLoss, TD3Loss

__all__ = ["fit_critic_prior", "teacher_state_values"]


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


def fit_critic_prior(
    loss: DDPGLoss | TD3Loss,
    observation: torch.Tensor,
    abstract_state: torch.Tensor,
    state_values: torch.Tensor,
    action_spec: Bounded,
    *,
    steps: int = 3000,
    batch_size: int = 256,
    lr: float = 1e-3,
    seed: int = 0,
    observation_key: str = "observation",
    onehot_key: str = "automaton_onehot",
    action_key: str = "action",
) -> float:
    """Fit the critic(s) of ``loss`` to the teacher's lifted state values; returns the final MSE.

    Args:
        loss: the student's ``DDPGLoss``/``TD3Loss`` (or a ``Distillation*Loss``); every critic
            (TD3's two) is fitted with Adam, then copied into the target critics.
        observation: float ``[N, d]``, the student observations of N dataset states.
        abstract_state: long ``[N]``, ``φ_s`` of the same states, indices into ``state_values``.
        state_values: float ``[S, Q]``, e.g. :func:`teacher_state_values` of the teacher's table;
            ``Q`` is the number of automaton states, the width of the critic's one-hot input.
        action_spec: the student's ``Bounded`` action spec; uniform random actions in its box
            are paired with the states (the prior does not depend on the action).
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
    """
    critic, parameter_sets, params, target = _critics(loss)
    if not isinstance(observation, torch.Tensor) or not observation.is_floating_point() or observation.ndim != 2:
        raise TypeError(f"observation must be a float tensor [N, d], got {getattr(observation, 'shape', observation)}")
    if not isinstance(state_values, torch.Tensor) or not state_values.is_floating_point() or state_values.ndim != 2:
        raise TypeError("state_values must be a float tensor [num_abstract_states, num_automaton_states]")
    if not isinstance(abstract_state, torch.Tensor) or abstract_state.is_floating_point() or \
            abstract_state.dtype == torch.bool or abstract_state.shape != observation.shape[:1]:
        raise TypeError(f"abstract_state must be an integer tensor [N] = [{observation.shape[0]}], got "
                        f"{getattr(abstract_state, 'dtype', type(abstract_state).__name__)} "
                        f"{list(getattr(abstract_state, 'shape', []))}")
    if observation.shape[0] == 0:
        raise ValueError("observation must hold at least one state")
    low, high = (int(v) for v in abstract_state.aminmax())
    if low < 0 or high >= state_values.shape[0]:
        raise ValueError(f"abstract_state must lie in [0, {state_values.shape[0]}), got values in [{low}, {high}]")
    for name, value in (("steps", steps), ("batch_size", batch_size)):
        if isinstance(value, bool) or not isinstance(value, int) or value < 1:
            raise ValueError(f"{name} must be an int >= 1, got {value!r}")
    if not isinstance(action_spec, Bounded):
        raise TypeError(f"action_spec must be a Bounded (continuous) spec, got {type(action_spec).__name__}")
    low_action, high_action = action_spec.space.low.float(), action_spec.space.high.float()
    missing = {observation_key, onehot_key, action_key} - {k if isinstance(k, str) else k[-1] for k in critic.in_keys}
    if missing:
        raise ValueError(f"the critic reads {list(critic.in_keys)}, not {sorted(missing)}: set the *_key arguments")

    num_automaton_states = state_values.shape[1]
    onehot = torch.eye(num_automaton_states)
    generator = torch.Generator().manual_seed(seed)
    draw_rows = balanced_sampler(abstract_state)
    optimizer = torch.optim.Adam(list(params.values(True, True)), lr=lr)
    out_key = critic.out_keys[0]
    for _ in range(steps):
        rows = draw_rows(batch_size, generator)
        omega = torch.randint(0, num_automaton_states, (batch_size,), generator=generator)
        action = low_action + (high_action - low_action) * torch.rand(batch_size, *low_action.shape,
                                                                      generator=generator)
        batch = TensorDict({observation_key: observation[rows], onehot_key: onehot[omega], action_key: action},
                           [batch_size])
        goal = state_values[abstract_state[rows], omega].unsqueeze(-1)
        error = 0.0
        for weights in parameter_sets:
            with weights.to_module(critic):
                error = error + (critic(batch.clone()).get(out_key) - goal).pow(2).mean()
        optimizer.zero_grad()
        error.backward()
        optimizer.step()
    with torch.no_grad():
        for online, copy in zip(params.values(True, True), target.values(True, True)):
            copy.copy_(online)
    return float(error.detach()) / len(parameter_sets)

