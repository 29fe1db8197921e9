"""Tabular Q-learning: a Q-table over ``(position, ω)`` written from whole batches with tensor
ops, its targets from TorchRL's ``DQNLoss`` value estimator (or ``DistillationDQNLoss``)."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import torch
from tensordict import TensorDictBase
from tensordict.nn import TensorDictModule, TensorDictModuleBase, TensorDictSequential
from torch import nn
from torchrl.data import OneHot
from torchrl.envs import EnvBase, ExplorationType
from torchrl.envs.utils import exploration_type
from torchrl.modules import EGreedyModule

from torchrl_automaton.objectives import DistillationDQNLoss, init_table_from_automaton_q, lift_teacher_table
from torchrl_automaton.trainers.builders import (
    Agent,
    discrete_size,
    num_discrete_actions,
    q_value_parts,
    target_updater,
)
from torchrl_automaton.trainers.config import EpsilonGreedyConfig, check_fields
from torchrl_automaton.trainers.registry import Algorithm, TeacherStart, register_algorithm

__all__ = ["QLearningConfig", "TableAgent", "TableExplorationPolicy", "TabularQ"]


@dataclass
class QLearningConfig(EpsilonGreedyConfig):
    """Tabular Q-learning (``conf/algo/qlearning.yaml``; the teacher's too). ``lr`` is the
    table's step α; ``q_init`` the initial value of every entry (> 0: optimistic exploration).
    ``target_update`` is ``"none"`` (target = the table) or ``"hard"`` (a periodic copy).

    Example:
        >>> QLearningConfig(target_update="soft").validate()  # doctest: +ELLIPSIS
        Traceback (most recent call last):
        ...
        ValueError: QLearningConfig.target_update='soft' is not tabular Q-learning; ...
    """

    algo: str = "qlearning"
    q_init: float = 0.0

    def validate(self) -> QLearningConfig:
        super().validate()
        check_fields(self, reals=("q_init",))
        if self.target_update == "soft":
            raise ValueError("QLearningConfig.target_update='soft' is not tabular Q-learning; use 'none' "
                             "(target = online) or 'hard'")
        return self


class TabularQ(nn.Module):
    """A Q-table ``Q[n_1, …, n_k, num_actions]`` indexed by k discrete inputs.

    Each input is a long index ``[*B]`` (``position``, ``automaton_state``) or a bool/0-1 vector
    ``[*B, m]`` (``task_flags``), read as an m-bit binary number (its size is then ``2**m``).
    The table starts at ``init`` (0 by default, as in classic Q-learning).

    Args:
        sizes: number of values of each input.
        num_actions: number of discrete actions.
        init: initial value of every entry.

    Example:
        >>> import torch
        >>> table = TabularQ((25, 8), num_actions=4)
        >>> table(torch.tensor([3, 24]), torch.tensor([0, 7])).shape
        torch.Size([2, 4])
        >>> TabularQ((4,), 2)(torch.tensor([[True, False]])).shape  # a 2-bit flag vector
        torch.Size([1, 2])
    """

    def __init__(self, sizes: Sequence[int], num_actions: int, init: float = 0.0) -> None:
        super().__init__()
        sizes = tuple(sizes)
        if not sizes or not all(isinstance(n, int) and n > 0 for n in sizes):
            raise ValueError(f"sizes must be a non-empty sequence of positive ints, got {sizes!r}")
        if not isinstance(num_actions, int) or num_actions < 1:
            raise ValueError(f"num_actions must be a positive int, got {num_actions!r}")
        self.sizes = sizes
        self.num_actions = num_actions
        self.table = nn.Parameter(torch.full((*sizes, num_actions), float(init)))

    def index(self, *inputs: torch.Tensor) -> tuple[torch.Tensor, ...]:
        """The table index ``(i_1, …, i_k)`` of each input (flag vectors → binary numbers)."""
        if len(inputs) != len(self.sizes):
            raise ValueError(f"TabularQ expects {len(self.sizes)} inputs, got {len(inputs)}")
        out = []
        for x in inputs:
            if x.dtype == torch.bool or x.is_floating_point():
                # A flag vector: a row's bits form the index, bit 0 first.
                weights = 2 ** torch.arange(x.shape[-1], device=x.device)
                x = (x.long() * weights).sum(-1)
            out.append(x.long())
        return tuple(out)

    def forward(self, *inputs: torch.Tensor) -> torch.Tensor:
        return self.table[self.index(*inputs)]

    @torch.no_grad()
    def update_(self, index: Sequence[torch.Tensor], action: torch.Tensor, target: torch.Tensor,
                alpha: float) -> torch.Tensor:
        """Move ``Q[index, action]`` towards ``target`` with step ``alpha`` for a whole batch, in place.

        ``index`` is the table index of each transition (as :meth:`index` returns it, k long
        tensors ``[B]``), ``action`` long ``[B]``, ``target`` float ``[B]``, computed by the
        caller from the table as it was before this call. Returns the TD errors
        ``target − Q[index, action]`` (before the update), ``[B]``.

        Two transitions of one batch on the same entry: the entry ends where applying the
        transitions one at a time, in batch order, with these targets would leave it. An entry
        ``q`` hit k times with targets ``y_1 … y_k`` becomes
        ``(1 − α)^k·q + Σ_i α·(1 − α)^(k − i)·y_i``; with one hit that is ``q + α·(y − q)``.
        A stable sort groups the hits of each entry (their batch order kept) and one
        ``index_add_`` sums each group. Only the targets are batch-synchronous: a target that
        reads an entry written earlier in the batch sees its value before the batch, as DQN's
        targets all come from one network state.

        Example:
            >>> import torch
            >>> q = TabularQ((2,), num_actions=1)
            >>> s, a = torch.tensor([0, 0, 1]), torch.zeros(3, dtype=torch.long)
            >>> q.update_((s,), a, torch.tensor([1.0, 1.0, 4.0]), alpha=0.5).tolist()
            [1.0, 1.0, 4.0]
            >>> q.table[:, 0].tolist()   # entry 0: 0 → 0.5 → 0.75; entry 1: 0 → 2
            [0.75, 2.0]
        """
        index = tuple(index)
        if len(index) != len(self.sizes):
            raise ValueError(f"TabularQ.update_ expects {len(self.sizes)} index tensors, got {len(index)}")
        if not isinstance(alpha, (int, float)) or isinstance(alpha, bool) or not alpha > 0:
            raise ValueError(f"alpha must be a real number > 0, got {alpha!r}")
        batch = action.shape
        if action.ndim != 1 or target.shape != batch or any(i.shape != batch for i in index):
            raise ValueError(f"index, action and target must all have shape [B]; got index "
                             f"{[list(i.shape) for i in index]}, action {list(action.shape)}, target "
                             f"{list(target.shape)}")
        flat = torch.zeros_like(action)
        for i, (x, n) in enumerate(zip((*index, action), (*self.sizes, self.num_actions))):
            if x.numel() and not bool(((x >= 0) & (x < n)).all()):
                what = "action" if i == len(self.sizes) else f"index {i}"
                raise ValueError(f"{what} must lie in [0, {n}), got values in "
                                 f"[{int(x.min())}, {int(x.max())}]")
            flat = flat * n + x
        values = self.table.view(-1)
        target = target.to(values.dtype)
        td_error = target - values[flat]
        entries, order = torch.sort(flat, stable=True)
        unique, group, hits = torch.unique_consecutive(entries, return_inverse=True, return_counts=True)
        # later = how many hits of the same entry come after this one in batch order
        first = hits.cumsum(0) - hits
        later = (hits[group] - 1) - (torch.arange(flat.numel(), device=flat.device) - first[group])
        keep = 1.0 - alpha
        weights = alpha * torch.pow(torch.tensor(keep, dtype=values.dtype, device=values.device), later)
        pulled = torch.zeros(unique.numel(), dtype=values.dtype, device=values.device)
        pulled.index_add_(0, group, weights * target[order])
        values[unique] = values[unique] * keep ** hits.to(values.dtype) + pulled
        return td_error


class TableExplorationPolicy(TensorDictModuleBase):
    """``TensorDictSequential(policy, EGreedyModule)`` of a table agent, in one module.

    It writes what that chain writes (``action_value``, ``action``, ``chosen_action_value``)
    from the same table, ε and action spec, drawing the same random numbers in the same order
    (tested), without the TensorDict plumbing of three modules: it takes about half the time
    of the chain, which at 16 envs was a quarter of an env step. Categorical action specs only.

    With ``generators`` (a seed batch, :func:`~torchrl_automaton.trainers.train_seeds`) the rows
    are K equal blocks and block k draws its coins, then its random actions, from
    ``generators[k]``: the very numbers a single run of that seed draws from torch's global
    generator.

    Args:
        value: the ``TensorDictModule`` around the :class:`TabularQ` (``policy[0]``).
        exploration: the ``EGreedyModule`` whose ``eps`` is annealed.
        generators: one ``torch.Generator`` per block of rows (``None``: torch's global one).
    """

    def __init__(self, value: TensorDictModule, exploration: EGreedyModule,
                 generators: Sequence[torch.Generator] | None = None) -> None:
        super().__init__()
        self.value = value
        self.exploration = exploration
        self.in_keys = list(value.in_keys)
        self.out_keys = ["action_value", "action", "chosen_action_value"]
        self._action_spec = exploration.spec["action"]
        if generators is not None and (not generators or not all(isinstance(g, torch.Generator)
                                                                 for g in generators)):
            raise TypeError("generators must be a non-empty sequence of torch.Generator (one per block of rows)")
        if generators is not None and getattr(self._action_spec, "mask", None) is not None:
            raise ValueError("a seed batch's exploration draws uniform random actions: a masked action spec "
                             "is not supported")
        self.generators = None if generators is None else list(generators)

    def _random_draws(self, shape: torch.Size, device) -> tuple[torch.Tensor, torch.Tensor]:
        """Every row's coin ``U[0, 1)`` and random action, in EGreedyModule's order per block."""
        spec = self._action_spec
        if self.generators is None:
            return torch.rand(shape, device=device), spec.rand(shape)
        blocks = len(self.generators)
        if len(shape) != 1 or shape[0] % blocks:
            raise ValueError(f"a seed batch of {blocks} blocks needs [K·N] rows, got {list(shape)}")
        rows = shape[0] // blocks
        coins, actions = [], []
        for generator in self.generators:
            coins.append(torch.rand(rows, generator=generator, device=device))
            actions.append(torch.randint(0, spec.space.n, (rows, *spec.shape), generator=generator,
                                         device=spec.device, dtype=spec.dtype))
        return torch.cat(coins), torch.cat(actions)

    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        values = self.value.module(*(tensordict.get(k) for k in self.in_keys))
        action = torch.argmax(values, dim=-1)
        chosen = values.gather(-1, action.unsqueeze(-1))
        if exploration_type() in (ExplorationType.RANDOM, None):
            # EGreedyModule's draws: the coin of every row first, then the random actions.
            coin, random = self._random_draws(tensordict.shape, values.device)
            action = torch.where(coin < self.exploration.eps, random, action)
        tensordict.set("action_value", values)
        tensordict.set("action", action)
        tensordict.set("chosen_action_value", chosen)
        return tensordict


@dataclass
class TableAgent(Agent):
    """The tabular Q-learning agent: a :class:`TabularQ` updated from a whole batch with tensor ops.

    It is an :class:`Agent` like the others (the loop calls :meth:`update` on each chunk or
    replay sample), and keeps TorchRL's ``DQNLoss`` (or a subclass such as
    ``DistillationDQNLoss``) as ``loss``: the loss holds the table's parameters and target
    copy, its ``state_dict`` is what a checkpoint saves, and its value estimator computes the
    targets. ``optimizers`` is empty: there is no gradient step.

    One update on a batch of B transitions:

    1. ``Q_next = max_a' Q_target[s', ω', a']`` for all B rows at once (``Q_target`` is the
       table itself with ``target_update="none"``, else the loss's hard-updated copy);
    2. ``y = loss.value_estimator.value_estimate(batch, next_value=Q_next)``: TD(0)
       ``r + γ·(1 − terminated)·Q_next`` with the loss's γ and keys, blended with the
       teacher as ``β·Q_avg[ω,σ] + (1 − β)·y`` when the estimator is a
       ``DistillationEstimator`` (which also counts the batch into η); CRM's counterfactual
       rows are ordinary rows of the batch;
    3. :meth:`TabularQ.update_` with step ``alpha``: every row's entry moves towards its
       target; several rows on one entry act as if applied one after the other in batch order
       (see there). With ``batch_size=1`` and no replay this is online Q-learning.

    Attributes:
        alpha: the step size α (``TrainConfig.lr``).
        table_key: where the table sits in ``loss.value_network_params`` and
            ``loss.target_value_network_params``.
    """

    alpha: float = 0.5
    table_key: tuple[str, ...] = ()

    @property
    def table(self) -> TabularQ:
        """The Q-table module the policy reads (``policy[0].module``)."""
        return self.policy[0].module

    def update(self, batch: TensorDictBase, step: int = 0) -> float:
        """One tabular update on the whole ``batch``; returns the summed squared TD error."""
        table = self.table
        with torch.no_grad():
            index = table.index(*(batch.get(k) for k in self.in_keys))
            next_index = table.index(*(batch.get(("next", k)) for k in self.in_keys))
            target_table = self.loss.target_value_network_params.get(self.table_key)
            reward = batch.get(("next", self.loss.tensor_keys.reward))
            next_value = target_table[next_index].max(-1).values.reshape(reward.shape).to(reward.dtype)
            target = self.loss.value_estimator.value_estimate(batch, next_value=next_value)
            action = batch.get(self.loss.tensor_keys.action)
            if action.ndim == 2:  # a one-hot action space
                action = action.argmax(-1)
            td_error = table.update_(index, action.long(), target.reshape(action.shape[0]), self.alpha)
        if self.target_updater is not None:
            self.target_updater.step()
        return float(td_error.pow(2).sum())


def build(env: EnvBase, cfg: QLearningConfig, in_keys: Sequence[str], observation_spec, action_spec,
          loss_cls, loss_kwargs) -> TableAgent:
    sizes = [discrete_size(observation_spec[k], k) for k in in_keys]
    net = TabularQ(sizes, num_discrete_actions(action_spec), init=cfg.q_init)
    policy, loss, exploration = q_value_parts(env, cfg, net, in_keys, action_spec, loss_cls, loss_kwargs,
                                              tabular=True)
    exploration_policy: TensorDictModuleBase = TensorDictSequential(policy, exploration)
    if not isinstance(action_spec, OneHot):
        exploration_policy = TableExplorationPolicy(policy[0], exploration)
    table = policy[0].module.table
    table_key = next(k for k, v in loss.value_network_params.items(True, True) if v.data_ptr() == table.data_ptr())
    return TableAgent(policy, exploration_policy, exploration, loss, [], target_updater(loss, cfg), tuple(in_keys),
                      alpha=cfg.lr, table_key=table_key)


def lifted_start(agent: TableAgent, start: TeacherStart, env) -> dict:
    """The teacher's table through φ_s: ``Q[s, ω, a] = Q_T[φ_s(s), ω, a]``."""
    lift_teacher_table(agent.table, start.table, start.state_abstraction)
    return {}


def paper_start(agent: TableAgent, start: TeacherStart, env) -> dict:
    """Paper §4.3: the student's Q-table starts from the teacher's automaton-level values."""
    init_table_from_automaton_q(agent.table, start.automaton_q)
    return {}


register_algorithm(Algorithm(name="qlearning", config=QLearningConfig, discrete=True, tabular=True, build=build,
                             distillation_loss=DistillationDQNLoss, lifted_start=lifted_start,
                             paper_start=paper_start))
