"""DQN: an MLP over ``observation ⊕ automaton_onehot``, TorchRL's ``DQNLoss`` (optionally
double DQN), Adam, hard or soft target updates."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import torch
from tensordict.nn import TensorDictSequential
from torchrl.envs import EnvBase

from torchrl_automaton.objectives import DistillationDQNLoss, fit_q_prior
from torchrl_automaton.trainers.builders import Agent, ConcatMLP, num_discrete_actions, q_value_parts, target_updater
from torchrl_automaton.trainers.config import EpsilonGreedyConfig, check_fields, check_hidden
from torchrl_automaton.trainers.registry import Algorithm, TeacherStart, register_algorithm

__all__ = ["DQNConfig"]


@dataclass
class DQNConfig(EpsilonGreedyConfig):
    """DQN (``conf/algo/dqn.yaml``): ``hidden`` layer widths, ``double_dqn`` targets, Adam's
    ``adam_eps`` (its ε: gradients far below it take steps far below ``lr``).

    Example:
        >>> DQNConfig(hidden=[128, 128], double_dqn=True).validate().algo
        'dqn'
    """

    algo: str = "dqn"
    double_dqn: bool = False
    hidden: tuple[int, ...] = field(default_factory=lambda: (64, 64))
    adam_eps: float = 1e-8

    def validate(self) -> DQNConfig:
        super().validate()
        check_hidden(self)
        check_fields(self, reals=("adam_eps",))
        if not self.adam_eps > 0:
            raise ValueError(f"DQNConfig.adam_eps must be > 0, got {self.adam_eps}")
        return self


def build(env: EnvBase, cfg: DQNConfig, in_keys: Sequence[str], observation_spec, action_spec, loss_cls,
          loss_kwargs) -> Agent:
    net = ConcatMLP(num_discrete_actions(action_spec), cfg.hidden)
    policy, loss, exploration = q_value_parts(env, cfg, net, in_keys, action_spec, loss_cls, loss_kwargs,
                                              tabular=False, double_dqn=cfg.double_dqn)
    optimizers = [(torch.optim.Adam(list(loss.parameters()), lr=cfg.lr, eps=cfg.adam_eps), ("loss",), 1)]
    return Agent(policy, TensorDictSequential(policy, exploration), exploration, loss, optimizers,
                 target_updater(loss, cfg), tuple(in_keys))


def lifted_start(agent: Agent, start: TeacherStart, env) -> dict:
    """The Q-network fitted to the teacher's table lifted through φ_s (and φ_a)."""
    mse = fit_q_prior(agent.loss, start.observation, start.cells, start.table,
                      action_abstraction=start.action_abstraction, seed=start.seed)
    print(f"[student] Q-network prior fitted to the teacher's lifted table (MSE {mse:.2g})")
    return {"q_prior": {"mse": round(mse, 6), "states": start.observation.shape[0]}}


register_algorithm(Algorithm(name="dqn", config=DQNConfig, discrete=True, tabular=False, build=build,
                             distillation_loss=DistillationDQNLoss, lifted_start=lifted_start))
