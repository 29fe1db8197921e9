"""Per-algorithm agents: networks, exploration, TorchRL loss, optimizers and target updates.

Every agent is built around TorchRL's own loss (``DQNLoss``, ``DDPGLoss``, ``TD3Loss``) or a
subclass of it passed as ``loss_cls`` (the distillation losses of
``torchrl_automaton.objectives``), so :func:`~torchrl_automaton.trainers.train` is one loop.
The deep agents take gradient steps on it; the tabular agent (:class:`TableAgent`) takes its
targets from the same loss's value estimator and writes them into the table with tensor ops.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import torch
from tensordict import TensorDictBase
from tensordict.nn import TensorDictModule, TensorDictModuleBase, TensorDictSequential
from torch import nn
from torchrl.data import Binary, Categorical, Composite, OneHot, TensorSpec
from torchrl.envs import EnvBase, ExplorationType
from torchrl.envs.utils import exploration_type
from torchrl.modules import (
    MLP,
    AdditiveGaussianModule,
    EGreedyModule,
    OrnsteinUhlenbeckProcessModule,
    QValueModule,
    TanhModule,
    ValueOperator,
)
from torchrl.objectives import (
    DDPGLoss,
    DQNLoss,
    HardUpdate,
    LossModule,
    SoftUpdate,
    TD3Loss,
)
from torchrl.objectives.utils import TargetNetUpdater

from torchrl_automaton.trainers.config import TrainConfig

__all__ = ["Agent", "ConcatMLP", "TableAgent", "TableExplorationPolicy", "TabularQ", "agent_in_keys", "build_agent"]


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


class ConcatMLP(nn.Module):
    """An MLP over the concatenation of its inputs (cast to float), e.g. observation ⊕ one-hot ω.

    Example:
        >>> import torch
        >>> net = ConcatMLP(out_features=4, hidden=(8,))
        >>> net(torch.zeros(2, 10), torch.ones(2, 3, dtype=torch.bool)).shape
        torch.Size([2, 4])
    """

    def __init__(self, out_features: int, hidden: Sequence[int] = (64, 64)) -> None:
        super().__init__()
        # LazyLinear first layer: the input width follows whatever keys the baseline feeds in.
        self.mlp = MLP(out_features=out_features, num_cells=list(hidden), activation_class=nn.ReLU)

    def forward(self, *inputs: torch.Tensor) -> torch.Tensor:
        return self.mlp(torch.cat([x.float() for x in inputs], -1))


def agent_in_keys(algo: str, baseline: str) -> tuple[str, ...]:
    """The tensordict entries an agent's networks read, per algorithm and baseline.

    Example:
        >>> agent_in_keys("qlearning", "no_distill"), agent_in_keys("dqn", "qas")
        (('position', 'automaton_state'), ('observation', 'task_flags'))
    """
    tabular = algo == "qlearning"
    if baseline == "no_automaton":
        return ("position",) if tabular else ("observation",)
    if baseline == "qas":
        return ("position", "task_flags") if tabular else ("observation", "task_flags")
    return ("position", "automaton_state") if tabular else ("observation", "automaton_onehot")


@dataclass
class Agent:
    """What the loop needs from an algorithm.

    Attributes:
        policy: the greedy policy (evaluation).
        exploration_policy: ``policy`` followed by the exploration module (collection).
        exploration: the ε-greedy / Gaussian module, annealed with ``.step(frames)``.
        loss: a TorchRL ``LossModule``; its output ``loss_*`` entries are minimised.
        optimizers: ``(optimizer, loss keys, period)``: the optimizer steps on the sum of those
            loss entries every ``period`` gradient steps (TD3's delayed actor has period 2).
        target_updater: ``HardUpdate``/``SoftUpdate`` stepped after every gradient step, or ``None``.
        in_keys: the entries the networks read.
        actor_penalty: weight of ``mean(param²)``, the tanh actor's squared pre-activation,
            added whenever the actor is updated (DDPG/TD3; ``TrainConfig.actor_penalty``).
    """

    policy: TensorDictModuleBase
    exploration_policy: TensorDictModuleBase
    exploration: nn.Module
    loss: LossModule
    optimizers: list[tuple[torch.optim.Optimizer, tuple[str, ...], int]]
    target_updater: TargetNetUpdater | None
    in_keys: tuple[str, ...] = field(default_factory=tuple)
    actor_penalty: float = 0.0

    def update(self, batch: TensorDictBase, step: int = 0) -> float:
        """One gradient step on ``batch``; ``step`` (the gradient-step count) drives the periods.

        Sums the loss entries of the optimizers due at ``step``, backpropagates once, steps
        them and then the target updater. Returns the summed loss.
        """
        out = self.loss(batch)
        active = [(opt, keys) for opt, keys, period in self.optimizers if step % period == 0]
        total = sum(out.get(k) for _, keys in active for k in keys)
        if self.actor_penalty and any("loss_actor" in keys for _, keys in active):
            # A saturated tanh has no gradient left to turn the action with; keep it out of there.
            with self.loss.actor_network_params.to_module(self.loss.actor_network):
                pre = self.loss.actor_network(batch.select(*self.in_keys).clone()).get("param")
            total = total + self.actor_penalty * pre.pow(2).mean()
        for opt, _ in active:
            opt.zero_grad(set_to_none=True)
        total.backward()
        for opt, _ in active:
            opt.step()
        if self.target_updater is not None:
            self.target_updater.step()
        return float(total.detach())


class TableExplorationPolicy(TensorDictModuleBase):
    """``TensorDictSequential(policy, EGreedyModule)`` of a table agent, in one module.

    It writes what that chain writes (``action_value``, ``action``, ``chosen_action_value``)
    from the same table, ε and action spec, drawing the same random numbers in the same order
    (tested), without the TensorDict plumbing of three modules: it takes about half the time
    of the chain, which at 16 envs was a quarter of an env step. Categorical action specs only.

    Args:
        value: the ``TensorDictModule`` around the :class:`TabularQ` (``policy[0]``).
        exploration: the ``EGreedyModule`` whose ``eps`` is annealed.
    """

    def __init__(self, value: TensorDictModule, exploration: EGreedyModule) -> None:
        super().__init__()
        self.value = value
        self.exploration = exploration
        self.in_keys = list(value.in_keys)
        self.out_keys = ["action_value", "action", "chosen_action_value"]
        self._action_spec = exploration.spec["action"]

    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        values = self.value.module(*(tensordict.get(k) for k in self.in_keys))
        action = torch.argmax(values, dim=-1)
        chosen = values.gather(-1, action.unsqueeze(-1))
        if exploration_type() in (ExplorationType.RANDOM, None):
            # EGreedyModule's draws: the coin of every row first, then the random actions.
            explore = torch.rand(tensordict.shape, device=values.device) < self.exploration.eps
            action = torch.where(explore, self._action_spec.rand(tensordict.shape), action)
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


def _discrete_size(spec: TensorSpec, key: str) -> int:
    if isinstance(spec, Binary):
        return 2 ** int(spec.shape[-1])
    if isinstance(spec, Categorical) and not isinstance(spec, OneHot):
        return int(spec.space.n)
    raise TypeError(f"a tabular agent needs a discrete index entry {key!r} (Categorical or Binary spec), "
                    f"got {type(spec).__name__}")


def _check_keys(env: EnvBase, in_keys: Sequence[str], baseline: str) -> Composite:
    observation_spec = env.observation_spec_unbatched if hasattr(env, "observation_spec_unbatched") \
        else env.observation_spec
    missing = [k for k in in_keys if k not in observation_spec.keys(True, True)]
    if missing:
        hint = (" (wrap the env in AutomatonTransform(dfa, onehot=True), e.g. with make_agent_env)"
                if any(k.startswith("automaton") for k in missing) else "")
        raise ValueError(f"baseline {baseline!r} reads {list(in_keys)} but the env's observation spec lacks "
                         f"{missing}{hint}")
    return observation_spec


def _make_loss(default_cls: type, loss_cls: type | None, args: tuple, kwargs: dict, loss_kwargs: dict | None):
    cls = default_cls if loss_cls is None else loss_cls
    if not (isinstance(cls, type) and issubclass(cls, LossModule)):
        raise TypeError(f"loss_cls must be a TorchRL LossModule subclass, got {cls!r}")
    return cls(*args, **{**kwargs, **(loss_kwargs or {})})


def build_agent(
    env: EnvBase,
    cfg: TrainConfig,
    *,
    loss_cls: type[LossModule] | None = None,
    loss_kwargs: dict[str, Any] | None = None,
) -> Agent:
    """Build the agent of ``cfg.algo`` for ``env`` (already wrapped for ``cfg.baseline``).

    * ``qlearning``: a :class:`TableAgent`: :class:`TabularQ` over ``(position, ω)`` +
      ``QValueModule``, ``DQNLoss`` with ``delay_value=False`` (target = online table, or a
      hard copy with ``target_update="hard"``) for its parameters and targets, and
      ``q ← q + α(y − q)`` (``α = lr``) applied to a whole batch at once.
    * ``dqn``: :class:`ConcatMLP` over ``observation ⊕ automaton_onehot``, Adam, optional double DQN.
    * ``ddpg`` / ``td3``: tanh-bounded actor and critic MLPs over the same inputs (the critic also
      reads ``action``), Adam for each, soft target updates (TD3: delayed actor, target smoothing).

    ``loss_cls`` replaces the default loss class (it must take the same positional networks and
    keyword arguments, e.g. ``DistillationDQNLoss``); ``loss_kwargs`` are passed to it
    (``automaton_q=…, rho=…``). Policies are built from ``env.action_spec_unbatched``.

    Example:
        >>> from torchrl_automaton.envs import make_env
        >>> from torchrl_automaton.trainers import TrainConfig, build_agent, make_agent_env
        >>> cfg = TrainConfig(algo="qlearning", target_update="none")
        >>> base = make_env("dungeon_quest", role="teacher", batch_size=[2])
        >>> env = make_agent_env(base, cfg, base.task_dfa())
        >>> agent = build_agent(env, cfg)
        >>> agent.policy(env.reset())["action"].shape
        torch.Size([2])
    """
    if not isinstance(cfg, TrainConfig):
        raise TypeError(f"cfg must be a TrainConfig, got {type(cfg).__name__}")
    cfg.validate()
    in_keys = agent_in_keys(cfg.algo, cfg.baseline)
    observation_spec = _check_keys(env, in_keys, cfg.baseline)
    action_spec = env.action_spec_unbatched
    if cfg.discrete != isinstance(action_spec, Categorical):
        raise ValueError(f"algo {cfg.algo!r} needs a {'discrete' if cfg.discrete else 'continuous'} action "
                         f"space, but the env's action spec is {type(action_spec).__name__}")
    if cfg.discrete:
        if isinstance(action_spec, OneHot):
            num_actions = int(action_spec.shape[-1])
        else:
            num_actions = int(action_spec.space.n)
        if cfg.algo == "qlearning":
            sizes = [_discrete_size(observation_spec[k], k) for k in in_keys]
            net: nn.Module = TabularQ(sizes, num_actions, init=cfg.q_init)
        else:
            net = ConcatMLP(num_actions, cfg.hidden)
        value = TensorDictModule(net, in_keys=list(in_keys), out_keys=["action_value"])
        policy = TensorDictSequential(value, QValueModule(spec=action_spec))
        policy(env.fake_tensordict().reshape(-1)[:1])  # materialise lazy layers before copying params
        tabular = cfg.algo == "qlearning"
        loss = _make_loss(DQNLoss, loss_cls, (policy,), {
            "loss_function": "l2", "delay_value": cfg.target_update != "none", "double_dqn": cfg.double_dqn,
            "action_space": action_spec, "reduction": "sum" if tabular else "mean"}, loss_kwargs)
        loss.make_value_estimator(gamma=cfg.gamma)
        optimizers = [] if tabular else [(torch.optim.Adam(list(loss.parameters()), lr=cfg.lr), ("loss",), 1)]
        exploration = EGreedyModule(action_spec, eps_init=cfg.eps_init, eps_end=cfg.eps_end,
                                    annealing_num_steps=max(cfg.eps_frames, 1))
    else:
        action_dim = int(action_spec.shape[-1])
        actor_net = TensorDictModule(ConcatMLP(action_dim, cfg.hidden), in_keys=list(in_keys), out_keys=["param"])
        policy = TensorDictSequential(actor_net, TanhModule(in_keys=["param"], out_keys=["action"], spec=action_spec))
        critic = ValueOperator(ConcatMLP(1, cfg.hidden), in_keys=[*in_keys, "action"])
        fake = env.fake_tensordict().reshape(-1)[:1]
        critic(policy(fake))
        if cfg.algo == "ddpg":
            loss = _make_loss(DDPGLoss, loss_cls, (policy, critic), {
                "loss_function": "l2", "delay_actor": True, "delay_value": True}, loss_kwargs)
            critic_key, period = "loss_value", 1
            critic_params = loss.value_network_params
        else:
            loss = _make_loss(TD3Loss, loss_cls, (policy, critic), {
                "action_spec": action_spec, "num_qvalue_nets": 2, "policy_noise": cfg.policy_noise,
                "noise_clip": cfg.noise_clip, "loss_function": "l2", "delay_actor": True, "delay_qvalue": True},
                loss_kwargs)
            critic_key, period = "loss_qvalue", cfg.policy_delay
            critic_params = loss.qvalue_network_params
        loss.make_value_estimator(gamma=cfg.gamma)
        optimizers = [
            (torch.optim.Adam(list(critic_params.values(True, True)), lr=cfg.lr), (critic_key,), 1),
            (torch.optim.Adam(list(loss.actor_network_params.values(True, True)), lr=cfg.lr), ("loss_actor",), period),
        ]
        if cfg.noise == "ou":
            # OU's own ε scales the process's noise; annealing it to end/init anneals σ as Gaussian does.
            exploration = OrnsteinUhlenbeckProcessModule(
                action_spec, eps_init=1.0, eps_end=cfg.noise_sigma_end / cfg.noise_sigma_init,
                annealing_num_steps=max(cfg.noise_frames, 1), theta=cfg.ou_theta, sigma=cfg.noise_sigma_init)
        else:
            exploration = AdditiveGaussianModule(action_spec, sigma_init=cfg.noise_sigma_init,
                                                 sigma_end=cfg.noise_sigma_end,
                                                 annealing_num_steps=max(cfg.noise_frames, 1))
    updater: TargetNetUpdater | None
    if cfg.target_update == "none":
        updater = None
    elif cfg.target_update == "hard":
        updater = HardUpdate(loss, value_network_update_interval=cfg.hard_update_period)
    else:
        updater = SoftUpdate(loss, tau=cfg.tau)
    exploration_policy = TensorDictSequential(policy, exploration)
    if cfg.algo == "qlearning":
        if not isinstance(action_spec, OneHot):
            exploration_policy = TableExplorationPolicy(policy[0], exploration)
        table = policy[0].module.table
        table_key = next(k for k, v in loss.value_network_params.items(True, True) if v.data_ptr() == table.data_ptr())
        return TableAgent(policy, exploration_policy, exploration, loss, optimizers, updater, in_keys,
                          alpha=cfg.lr, table_key=table_key)
    # validate() refuses an actor penalty for discrete algorithms
    return Agent(policy, exploration_policy, exploration, loss, optimizers, updater, in_keys,
                 actor_penalty=cfg.actor_penalty)
