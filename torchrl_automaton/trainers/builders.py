"""What every algorithm's agent is made of, and :func:`build_agent`, which builds the one
``cfg.algo`` names through its registry entry (:mod:`torchrl_automaton.trainers.registry`).

Every agent is built around TorchRL's own loss (``DQNLoss``, ``DDPGLoss``, ``TD3Loss``) or a
subclass of it passed as ``loss_cls`` (the distillation losses of
``torchrl_automaton.objectives``), so :func:`~torchrl_automaton.trainers.train` is one loop.
The deep agents take gradient steps on it; the tabular agent
(:class:`~torchrl_automaton.trainers.algorithms.qlearning.TableAgent`) takes its targets from
the same loss's value estimator and writes them into the table with tensor ops.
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
from torchrl.envs import EnvBase
from torchrl.modules import MLP, EGreedyModule, QValueModule
from torchrl.objectives import DQNLoss, HardUpdate, LossModule, SoftUpdate
from torchrl.objectives.utils import TargetNetUpdater

from torchrl_automaton.trainers.config import EpsilonGreedyConfig, TrainConfig
from torchrl_automaton.trainers.registry import algorithm

__all__ = ["Agent", "ConcatMLP", "agent_in_keys", "build_agent", "check_keys", "discrete_size", "make_loss",
           "num_discrete_actions", "q_value_parts", "target_updater"]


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
    tabular = algorithm(algo).tabular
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
            added whenever the actor is updated (DDPG/TD3; ``DDPGConfig.actor_penalty``).
        actor_penalty_margin: the penalty is on ``max(|param| − margin, 0)²`` instead
            (``DDPGConfig.actor_penalty_margin``; 0: on ``param²``).
        actor_anchor: weight of ``‖π(s) − π_0(s)‖²`` added whenever the actor is updated, ``π_0``
            the actor as the first update found it (``anchor_params``, kept in checkpoints;
            ``DDPGConfig.actor_anchor``), falling linearly to 0 over ``actor_anchor_steps``
            gradient steps (0: constant).
    """

    policy: TensorDictModuleBase
    exploration_policy: TensorDictModuleBase
    exploration: nn.Module
    loss: LossModule
    optimizers: list[tuple[torch.optim.Optimizer, tuple[str, ...], int]]
    target_updater: TargetNetUpdater | None
    in_keys: tuple[str, ...] = field(default_factory=tuple)
    actor_penalty: float = 0.0
    actor_penalty_margin: float = 0.0
    actor_anchor: float = 0.0
    actor_anchor_steps: int = 0
    anchor_params: TensorDictBase | None = field(default=None, init=False, repr=False)

    def update(self, batch: TensorDictBase, step: int = 0) -> float:
        """One gradient step on ``batch``; ``step`` (the gradient-step count) drives the periods.

        Sums the loss entries of the optimizers due at ``step``, backpropagates once, steps
        them and then the target updater. Returns the summed loss.
        """
        out = self.loss(batch)
        active = [(opt, keys) for opt, keys, period in self.optimizers if step % period == 0]
        total = sum(out.get(k) for _, keys in active for k in keys)
        actor_step = any("loss_actor" in keys for _, keys in active)
        if self.actor_anchor and self.anchor_params is None:
            self.anchor_params = self.loss.actor_network_params.detach().clone()
        anchor = self.actor_anchor * (max(0.0, 1.0 - step / self.actor_anchor_steps) if self.actor_anchor_steps
                                      else 1.0)
        if (self.actor_penalty or anchor) and actor_step:
            inputs = batch.select(*self.in_keys)
            with self.loss.actor_network_params.to_module(self.loss.actor_network):
                acted = self.loss.actor_network(inputs.clone())
            if self.actor_penalty:
                # A saturated tanh has no gradient left to turn the action with; keep it out of there.
                pre = acted.get("param")
                if self.actor_penalty_margin:
                    pre = (pre.abs() - self.actor_penalty_margin).clamp_min(0.0)
                total = total + self.actor_penalty * pre.pow(2).mean()
            if anchor:
                with torch.no_grad(), self.anchor_params.to_module(self.loss.actor_network):
                    start = self.loss.actor_network(inputs.clone()).get("action")
                total = total + anchor * (acted.get("action") - start).pow(2).sum(-1).mean()
        for opt, _ in active:
            opt.zero_grad(set_to_none=True)
        total.backward()
        for opt, _ in active:
            opt.step()
        if self.target_updater is not None:
            self.target_updater.step()
        return float(total.detach())


def discrete_size(spec: TensorSpec, key: str) -> int:
    if isinstance(spec, Binary):
        return 2 ** int(spec.shape[-1])
    if isinstance(spec, Categorical) and not isinstance(spec, OneHot):
        return int(spec.space.n)
    raise TypeError(f"a tabular agent needs a discrete index entry {key!r} (Categorical or Binary spec), "
                    f"got {type(spec).__name__}")


def check_keys(env: EnvBase, in_keys: Sequence[str], baseline: str) -> Composite:
    observation_spec = env.observation_spec_unbatched if hasattr(env, "observation_spec_unbatched") \
        else env.observation_spec
    missing = [k for k in in_keys if k not in observation_spec.keys(True, True)]
    if missing:
        hint = (" (wrap the env in AutomatonTransform(dfa, onehot=True), e.g. with make_agent_env)"
                if any(k.startswith("automaton") for k in missing) else "")
        raise ValueError(f"baseline {baseline!r} reads {list(in_keys)} but the env's observation spec lacks "
                         f"{missing}{hint}")
    return observation_spec


def make_loss(default_cls: type, loss_cls: type | None, args: tuple, kwargs: dict, loss_kwargs: dict | None):
    cls = default_cls if loss_cls is None else loss_cls
    if not (isinstance(cls, type) and issubclass(cls, LossModule)):
        raise TypeError(f"loss_cls must be a TorchRL LossModule subclass, got {cls!r}")
    return cls(*args, **{**kwargs, **(loss_kwargs or {})})


def num_discrete_actions(action_spec: TensorSpec) -> int:
    return int(action_spec.shape[-1]) if isinstance(action_spec, OneHot) else int(action_spec.space.n)


def q_value_parts(env: EnvBase, cfg: EpsilonGreedyConfig, net: nn.Module, in_keys: Sequence[str],
                  action_spec: TensorSpec, loss_cls: type | None, loss_kwargs: dict | None, *, tabular: bool,
                  double_dqn: bool = False) -> tuple[TensorDictSequential, LossModule, EGreedyModule]:
    """The greedy policy over ``net``'s action values, its ``DQNLoss`` (or ``loss_cls``) and the
    ε-greedy module: what the tabular and the DQN agent share."""
    value = TensorDictModule(net, in_keys=list(in_keys), out_keys=["action_value"])
    policy = TensorDictSequential(value, QValueModule(spec=action_spec))
    policy(env.fake_tensordict().reshape(-1)[:1])  # materialise lazy layers before copying params
    loss = make_loss(DQNLoss, loss_cls, (policy,), {
        "loss_function": "l2", "delay_value": cfg.target_update != "none", "double_dqn": double_dqn,
        "action_space": action_spec, "reduction": "sum" if tabular else "mean"}, loss_kwargs)
    loss.make_value_estimator(gamma=cfg.gamma)
    exploration = EGreedyModule(action_spec, eps_init=cfg.eps_init, eps_end=cfg.eps_end,
                                annealing_num_steps=max(cfg.eps_frames, 1))
    return policy, loss, exploration


def target_updater(loss: LossModule, cfg: TrainConfig) -> TargetNetUpdater | None:
    """``cfg.target_update``'s updater of ``loss``'s target networks (``None``: target = online)."""
    if cfg.target_update == "none":
        return None
    if cfg.target_update == "hard":
        return HardUpdate(loss, value_network_update_interval=cfg.hard_update_period)
    return SoftUpdate(loss, tau=cfg.tau)


def build_agent(
    env: EnvBase,
    cfg: TrainConfig,
    *,
    loss_cls: type[LossModule] | None = None,
    loss_kwargs: dict[str, Any] | None = None,
) -> Agent:
    """Build the agent of ``cfg.algo`` for ``env`` (already wrapped for ``cfg.baseline``), by its
    registry entry's ``build`` (:mod:`torchrl_automaton.trainers.algorithms`):

    * ``qlearning``: a ``TableAgent``: ``TabularQ`` over ``(position, ω)`` + ``QValueModule``,
      ``DQNLoss`` with ``delay_value=False`` (target = online table, or a hard copy with
      ``target_update="hard"``) for its parameters and targets, and ``q ← q + α(y − q)``
      (``α = lr``) applied to a whole batch at once.
    * ``dqn``: :class:`ConcatMLP` over ``observation ⊕ automaton_onehot``, Adam, optional double DQN.
    * ``ddpg`` / ``td3``: tanh-bounded actor and critic MLPs over the same inputs (the critic also
      reads ``action``), Adam for each, soft target updates (TD3: delayed actor, target smoothing).

    ``loss_cls`` replaces the default loss class (it must take the same positional networks and
    keyword arguments, e.g. ``DistillationDQNLoss``); ``loss_kwargs`` are passed to it
    (``automaton_q=…, rho=…``). Policies are built from ``env.action_spec_unbatched``.

    Example:
        >>> from torchrl_automaton.envs import make_env
        >>> from torchrl_automaton.trainers import QLearningConfig, build_agent, make_agent_env
        >>> cfg = QLearningConfig(target_update="none")
        >>> base = make_env("dungeon_quest", role="teacher", batch_size=[2])
        >>> env = make_agent_env(base, cfg, base.task_dfa())
        >>> agent = build_agent(env, cfg)
        >>> agent.policy(env.reset())["action"].shape
        torch.Size([2])
    """
    if not isinstance(cfg, TrainConfig):
        raise TypeError(f"cfg must be a TrainConfig, got {type(cfg).__name__}")
    cfg.validate()
    spec = algorithm(cfg.algo)
    in_keys = agent_in_keys(cfg.algo, cfg.baseline)
    observation_spec = check_keys(env, in_keys, cfg.baseline)
    action_spec = env.action_spec_unbatched
    if spec.discrete != isinstance(action_spec, Categorical):
        raise ValueError(f"algo {cfg.algo!r} needs a {'discrete' if spec.discrete else 'continuous'} action "
                         f"space, but the env's action spec is {type(action_spec).__name__}")
    return spec.build(env, cfg, in_keys, observation_spec, action_spec, loss_cls, loss_kwargs)
