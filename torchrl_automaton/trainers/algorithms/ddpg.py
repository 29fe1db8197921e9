"""DDPG: a tanh-bounded actor and a critic MLP over ``observation ⊕ automaton_onehot`` (the
critic also reads ``action``), TorchRL's ``DDPGLoss``, Adam for each, target networks; and the
actor-critic pieces TD3 shares (:mod:`torchrl_automaton.trainers.algorithms.td3`)."""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import torch
from tensordict.nn import TensorDictModule, TensorDictSequential
from torchrl.envs import EnvBase
from torchrl.modules import AdditiveGaussianModule, OrnsteinUhlenbeckProcessModule, TanhModule, ValueOperator
from torchrl.objectives import DDPGLoss, LossModule

from torchrl_automaton.objectives import (
    DistillationDDPGLoss,
    clone_teacher_policy,
    fit_actor_prior,
    fit_critic_prior,
)
from torchrl_automaton.trainers.builders import Agent, ConcatMLP, make_loss, target_updater
from torchrl_automaton.trainers.config import TrainConfig, check_fields, check_hidden
from torchrl_automaton.trainers.registry import Algorithm, TeacherStart, register_algorithm

__all__ = ["ActorCriticConfig", "DDPGConfig", "build_actor_critic", "lifted_start"]


@dataclass
class ActorCriticConfig(TrainConfig):
    """What DDPG and TD3 share.

    Attributes:
        hidden: hidden layer widths of the actor and critic MLPs.
        noise: continuous exploration, ``"gaussian"`` (independent per step) or ``"ou"``
            (Ornstein–Uhlenbeck, temporally correlated, reset at every episode start).
        noise_sigma_init, noise_sigma_end, noise_frames: the noise scale σ, annealed linearly
            over ``noise_frames`` frames (OU: the process's σ times an annealed factor 1 → end/init).
        ou_theta: the OU mean-reversion rate (time step 0.01, TorchRL's; larger θ forgets sooner).
        actor_penalty: weight of the squared pre-tanh actor output added to the actor loss,
            which keeps the actor out of tanh saturation (0: plain TorchRL loss).
        actor_penalty_margin: the pre-tanh magnitude the penalty leaves free: it is on
            ``max(|u| − margin, 0)²``, so with a margin a weak action is not pulled towards zero,
            only a saturating one back (0: on ``u²``).
        actor_anchor: weight of ``‖π(s) − π_0(s)‖²``, the squared distance of the actor's action
            from the action of the actor the first gradient step found (a student's start from
            the teacher), added whenever the actor is updated (0: none).
        actor_anchor_frames: the anchor's weight falls linearly to 0 over these student frames
            (0: it stays).
        actor_start: how the actor of a student that starts from the teacher begins:
            ``"ascent"`` on the critic fitted to the teacher's lifted table
            (:func:`~torchrl_automaton.objectives.fit_actor_prior`) or ``"clone"``, regressed onto
            the teacher's greedy actions through the prototype actions of φ_a
            (:func:`~torchrl_automaton.objectives.clone_teacher_policy`). The critic is fitted
            to the lifted table either way.
    """

    hidden: tuple[int, ...] = field(default_factory=lambda: (64, 64))
    noise: str = "gaussian"
    noise_sigma_init: float = 0.5
    noise_sigma_end: float = 0.1
    noise_frames: int = 20_000
    ou_theta: float = 0.15
    actor_penalty: float = 0.0
    actor_penalty_margin: float = 0.0
    actor_anchor: float = 0.0
    actor_anchor_frames: int = 0
    actor_start: str = "ascent"

    def validate(self) -> ActorCriticConfig:
        super().validate()
        name = type(self).__name__
        check_hidden(self)
        check_fields(self, ints=("noise_frames", "actor_anchor_frames"),
                     reals=("noise_sigma_init", "noise_sigma_end", "ou_theta", "actor_penalty", "actor_penalty_margin",
                            "actor_anchor"))
        if self.noise not in ("gaussian", "ou"):
            raise ValueError(f"{name}.noise must be 'gaussian' or 'ou', got {self.noise!r}")
        if self.target_update == "none":
            raise ValueError(f"{name}.target_update must be 'soft' or 'hard' for algo={self.algo!r} (its loss always "
                             "keeps target networks), got 'none'")
        for key in ("actor_penalty", "actor_anchor"):
            if not getattr(self, key) >= 0:
                raise ValueError(f"{name}.{key} must be >= 0, got {getattr(self, key)}")
        if not (self.actor_penalty_margin >= 0 and math.isfinite(self.actor_penalty_margin)):
            raise ValueError(f"{name}.actor_penalty_margin must be a finite number >= 0, got "
                             f"{self.actor_penalty_margin}")
        if self.actor_start not in ("ascent", "clone"):
            raise ValueError(f"{name}.actor_start must be 'ascent' or 'clone', got {self.actor_start!r}")
        if not self.ou_theta > 0:
            raise ValueError(f"{name}.ou_theta must be > 0, got {self.ou_theta}")
        if self.noise == "ou" and not self.noise_sigma_init > 0:
            raise ValueError(f"{name}.noise_sigma_init must be > 0 with noise='ou', got {self.noise_sigma_init}")
        return self


@dataclass
class DDPGConfig(ActorCriticConfig):
    """DDPG (``conf/algo/ddpg.yaml``).

    Example:
        >>> DDPGConfig(noise="ou").validate().algo
        'ddpg'
    """

    algo: str = "ddpg"


def build_actor_critic(env: EnvBase, cfg: ActorCriticConfig, in_keys: Sequence[str], action_spec,
                       make: Callable[[TensorDictSequential, ValueOperator], tuple[LossModule, str, int, object]]
                       ) -> Agent:
    """The actor, the critic, the loss ``make(policy, critic)`` returns with its critic loss key,
    actor period and critic parameters, one Adam each, and the exploration noise."""
    actor_net = TensorDictModule(ConcatMLP(int(action_spec.shape[-1]), cfg.hidden), in_keys=list(in_keys),
                                 out_keys=["param"])
    policy = TensorDictSequential(actor_net, TanhModule(in_keys=["param"], out_keys=["action"], spec=action_spec))
    critic = ValueOperator(ConcatMLP(1, cfg.hidden), in_keys=[*in_keys, "action"])
    critic(policy(env.fake_tensordict().reshape(-1)[:1]))  # materialise the lazy layers
    loss, critic_key, period, critic_params = make(policy, critic)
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
    return Agent(policy, TensorDictSequential(policy, exploration), exploration, loss, optimizers,
                 target_updater(loss, cfg), tuple(in_keys), actor_penalty=cfg.actor_penalty,
                 actor_penalty_margin=cfg.actor_penalty_margin, actor_anchor=cfg.actor_anchor,
                 actor_anchor_steps=cfg.actor_anchor_frames * cfg.utd // cfg.frames_per_batch)


def build(env: EnvBase, cfg: DDPGConfig, in_keys: Sequence[str], observation_spec, action_spec, loss_cls,
          loss_kwargs) -> Agent:
    def make(policy, critic):
        loss = make_loss(DDPGLoss, loss_cls, (policy, critic),
                         {"loss_function": "l2", "delay_actor": True, "delay_value": True}, loss_kwargs)
        return loss, "loss_value", 1, loss.value_network_params

    return build_actor_critic(env, cfg, in_keys, action_spec, make)


def lifted_start(agent: Agent, start: TeacherStart, env) -> dict:
    """The critic fitted to the teacher's table lifted through φ_s and φ_a, and the actor
    greedy on that critic (``actor_start="ascent"``) or cloned from the teacher's greedy
    actions (``"clone"``)."""
    mse = fit_critic_prior(agent.loss, start.observation, start.cells, start.table, env.action_spec_unbatched,
                           action_abstraction=start.action_abstraction, seed=start.seed)
    figures = {"mse": round(mse, 6), "states": start.observation.shape[0]}
    if start.actor_start == "clone":
        prototypes = getattr(start.action_abstraction, "prototypes", None)
        if prototypes is None:
            raise ValueError("actor_start='clone' needs prototype actions (the surrogate's φ_a a PrototypeActions), "
                             f"got {type(start.action_abstraction).__name__}")
        clone_mse = clone_teacher_policy(agent.loss, start.observation, start.cells, start.table, prototypes,
                                         seed=start.seed)
        print(f"[student] critic prior fitted to the teacher's lifted table (MSE {mse:.2g}); actor cloned from the "
              f"teacher's greedy actions (MSE {clone_mse:.2g})")
        return {"critic_prior": figures | {"actor_clone_mse": round(clone_mse, 6)}}
    actor_q = fit_actor_prior(agent.loss, start.observation, start.cells, start.table.shape[1], seed=start.seed)
    print(f"[student] critic prior fitted to the teacher's lifted table (MSE {mse:.2g}); actor greedy on it "
          f"(mean Q {actor_q:.3f})")
    return {"critic_prior": figures | {"actor_q": round(actor_q, 4)}}


register_algorithm(Algorithm(name="ddpg", config=DDPGConfig, discrete=False, tabular=False, build=build,
                             distillation_loss=DistillationDDPGLoss, lifted_start=lifted_start))
