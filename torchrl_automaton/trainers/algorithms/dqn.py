"""DQN: an MLP over ``observation ⊕ automaton_onehot``, TorchRL's ``DQNLoss`` (optionally
double DQN; with ``demo_margin`` DQfD's large-margin term on the offline rows), Adam, hard or soft
target updates."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import torch
from tensordict.nn import TensorDictSequential
from torchrl.envs import EnvBase

from torchrl_automaton.objectives import DistillationDQNLoss, LargeMarginDQNLoss, fit_q_prior, q_prior_agreement
from torchrl_automaton.trainers.builders import Agent, ConcatMLP, num_discrete_actions, q_value_parts, target_updater
from torchrl_automaton.trainers.config import EpsilonGreedyConfig, check_fields, check_hidden
from torchrl_automaton.trainers.registry import Algorithm, TeacherStart, register_algorithm

__all__ = ["DQNConfig"]


@dataclass
class DQNConfig(EpsilonGreedyConfig):
    """DQN (``conf/algo/dqn.yaml``): ``hidden`` layer widths, ``double_dqn`` targets, Adam's
    ``adam_eps`` (its ε: gradients far below it take steps far below ``lr``), and DQfD's
    large-margin term (Hester et al. 2018) on the rows each batch draws from the offline dataset:
    ``demo_margin`` its margin ``l`` (0: no term; DQfD's 0.8; needs ``offline_ratio > 0``) and
    ``demo_weight`` its λ (:class:`~torchrl_automaton.objectives.LargeMarginDQNLoss`).
    ``prior_steps``: Adam steps fitting the network to the teacher's lifted table
    (:func:`~torchrl_automaton.objectives.fit_q_prior`) for a student that starts from it.

    Example:
        >>> DQNConfig(hidden=[128, 128], double_dqn=True).validate().algo
        'dqn'
    """

    algo: str = "dqn"
    double_dqn: bool = False
    hidden: tuple[int, ...] = field(default_factory=lambda: (64, 64))
    adam_eps: float = 1e-8
    demo_margin: float = 0.0
    demo_weight: float = 1.0
    prior_steps: int = 20_000

    def validate(self) -> DQNConfig:
        super().validate()
        check_hidden(self)
        check_fields(self, positive_ints=("prior_steps",), reals=("adam_eps", "demo_margin", "demo_weight"))
        if not self.adam_eps > 0:
            raise ValueError(f"DQNConfig.adam_eps must be > 0, got {self.adam_eps}")
        for name in ("demo_margin", "demo_weight"):
            if getattr(self, name) < 0:
                raise ValueError(f"DQNConfig.{name} must be >= 0, got {getattr(self, name)}")
        if self.demo_margin and not self.offline_ratio:
            raise ValueError(f"DQNConfig.demo_margin={self.demo_margin} is DQfD's margin on the rows drawn from the "
                             "offline dataset: it needs offline_ratio > 0")
        return self


def build(env: EnvBase, cfg: DQNConfig, in_keys: Sequence[str], observation_spec, action_spec, loss_cls,
          loss_kwargs) -> Agent:
    keys = ("loss",)
    if cfg.demo_margin:
        if loss_cls is not None:
            raise ValueError(f"DQNConfig.demo_margin={cfg.demo_margin} builds DQfD's LargeMarginDQNLoss; it is not "
                             f"combined with another loss class ({loss_cls.__name__})")
        loss_cls, keys = LargeMarginDQNLoss, ("loss", "loss_margin")
        loss_kwargs = {"margin": cfg.demo_margin, "margin_weight": cfg.demo_weight, **(loss_kwargs or {})}
    net = ConcatMLP(num_discrete_actions(action_spec), cfg.hidden)
    policy, loss, exploration = q_value_parts(env, cfg, net, in_keys, action_spec, loss_cls, loss_kwargs,
                                              tabular=False, double_dqn=cfg.double_dqn)
    optimizers = [(torch.optim.Adam(list(loss.parameters()), lr=cfg.lr, eps=cfg.adam_eps), keys, 1)]
    return Agent(policy, TensorDictSequential(policy, exploration), exploration, loss, optimizers,
                 target_updater(loss, cfg), tuple(in_keys))


def lifted_start(agent: Agent, start: TeacherStart, env) -> dict:
    """The Q-network fitted to the teacher's table lifted through φ_s (and φ_a), and how often
    its greedy action is the teacher's on the dataset's states."""
    mse = fit_q_prior(agent.loss, start.observation, start.cells, start.table,
                      action_abstraction=start.action_abstraction, steps=start.prior_steps, seed=start.seed)
    agreement = q_prior_agreement(agent.loss, start.observation, start.cells, start.table,
                                  action_abstraction=start.action_abstraction)
    print(f"[student] Q-network prior fitted to the teacher's lifted table in {start.prior_steps:,} steps (MSE "
          f"{mse:.2g}; greedy as the teacher on {agreement:.1%} of the dataset's (state, ω))")
    return {"q_prior": {"mse": round(mse, 6), "states": start.observation.shape[0],
                        "greedy_agreement": round(agreement, 4)}}


register_algorithm(Algorithm(name="dqn", config=DQNConfig, discrete=True, tabular=False, build=build,
                             distillation_loss=DistillationDQNLoss, lifted_start=lifted_start))
