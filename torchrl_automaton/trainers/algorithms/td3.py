"""TD3: DDPG's actor and critics with TorchRL's ``TD3Loss``: two critics, a delayed actor and
target policy smoothing."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

from torchrl.envs import EnvBase
from torchrl.objectives import TD3Loss

from torchrl_automaton.objectives import DistillationTD3Loss
from torchrl_automaton.trainers.algorithms.ddpg import ActorCriticConfig, build_actor_critic, lifted_start
from torchrl_automaton.trainers.builders import Agent, make_loss
from torchrl_automaton.trainers.config import check_fields
from torchrl_automaton.trainers.registry import Algorithm, register_algorithm

__all__ = ["TD3Config"]


@dataclass
class TD3Config(ActorCriticConfig):
    """TD3 (``conf/algo/td3.yaml``): the actor steps every ``policy_delay`` critic steps; target
    actions are smoothed with clipped noise (``policy_noise``, ``noise_clip``).

    Example:
        >>> TD3Config(policy_delay=0).validate()
        Traceback (most recent call last):
        ...
        ValueError: TD3Config.policy_delay must be >= 1, got 0
    """

    algo: str = "td3"
    policy_delay: int = 2
    policy_noise: float = 0.2
    noise_clip: float = 0.5

    def validate(self) -> TD3Config:
        super().validate()
        check_fields(self, positive_ints=("policy_delay",), reals=("policy_noise", "noise_clip"))
        return self


def build(env: EnvBase, cfg: TD3Config, in_keys: Sequence[str], observation_spec, action_spec, loss_cls,
          loss_kwargs) -> Agent:
    def make(policy, critic):
        loss = make_loss(TD3Loss, loss_cls, (policy, critic), {
            "action_spec": action_spec, "num_qvalue_nets": 2, "policy_noise": cfg.policy_noise,
            "noise_clip": cfg.noise_clip, "loss_function": "l2", "delay_actor": True, "delay_qvalue": True},
            loss_kwargs)
        return loss, "loss_qvalue", cfg.policy_delay, loss.qvalue_network_params

    return build_actor_critic(env, cfg, in_keys, action_spec, make)


register_algorithm(Algorithm(name="td3", config=TD3Config, discrete=False, tabular=False, build=build,
                             distillation_loss=DistillationTD3Loss, lifted_start=lifted_start))
