"""The training configuration: one small dataclass for every algorithm and baseline."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

__all__ = ["ALGOS", "BASELINES", "MAX_SEED", "TrainConfig"]

#: the largest seed: numpy's generators take seeds below 2**32, and runs add frame counts to it
MAX_SEED = 2**31 - 1

#: valid :attr:`TrainConfig.algo` values
ALGOS: tuple[str, ...] = ("qlearning", "dqn", "ddpg", "td3")
#: valid :attr:`TrainConfig.baseline` values
BASELINES: tuple[str, ...] = ("distill", "no_distill", "no_automaton", "qas", "crm")

_DISCRETE = ("qlearning", "dqn")


@dataclass
class TrainConfig:
    """Hyperparameters of :func:`~torchrl_automaton.trainers.train` (teacher and student alike).

    Frames are env steps summed over the batch (``num_envs`` rows make ``num_envs`` frames per
    env step). After every collection of ``frames_per_batch`` frames (once
    ``init_random_frames`` have been collected) the loop makes ``utd`` gradient steps.

    Attributes:
        algo: ``"qlearning"`` (table over ``(position, ω)``), ``"dqn"``, ``"ddpg"`` or ``"td3"``.
        baseline: what the agent sees and is trained on (see :func:`make_agent_env`):
            ``"distill"``/``"no_distill"``/``"crm"`` — env ⊗ DFA with the product reward;
            ``"no_automaton"`` — raw observation, env reward; ``"qas"`` — observation ⊕
            ground-truth ``task_flags``, env reward. ``"distill"`` needs a distillation loss
            (``loss_cls``/``loss_kwargs`` of :func:`train`); ``"crm"`` adds counterfactual
            automaton transitions before every replay-buffer extension.
        total_frames, frames_per_batch, num_envs, init_random_frames: collection budget.
        replay: store transitions in a replay buffer of ``buffer_size`` and sample ``batch_size``;
            ``False`` trains on the fresh batch only, in order, in chunks of ``batch_size``
            (``utd`` is then the number of passes); with ``batch_size=1`` this is online Q-learning.
        utd: gradient steps (or passes, without replay) per collection.
        lr: learning rate (for ``qlearning`` the tabular α).
        gamma: discount (also the ProductReward's shaping γ in :func:`make_agent_env`).
        eps_init, eps_end, eps_frames: ε-greedy annealing (discrete) over ``eps_frames`` frames.
        noise: continuous exploration, ``"gaussian"`` (independent per step) or ``"ou"``
            (Ornstein–Uhlenbeck, temporally correlated, reset at every episode start).
        noise_sigma_init, noise_sigma_end, noise_frames: the noise scale σ, annealed linearly
            over ``noise_frames`` frames (OU: the process's σ times an annealed factor 1 → end/init).
        ou_theta: the OU mean-reversion rate (time step 0.01, TorchRL's; larger θ forgets sooner).
        actor_penalty: DDPG/TD3: weight of the squared pre-tanh actor output added to the actor
            loss, which keeps the actor out of tanh saturation (0: plain TorchRL loss).
        target_update: ``"hard"`` (every ``hard_update_period`` gradient steps), ``"soft"``
            (Polyak ``tau``) or ``"none"`` (target = online network; what ``qlearning`` uses).
        double_dqn: double DQN target (``dqn`` only).
        q_init: initial value of every Q-table entry (``qlearning``; > 0 is optimistic exploration).
        hidden: hidden layer widths of the MLPs.
        policy_delay, policy_noise, noise_clip: TD3.
        eval_every: frames between greedy evaluations (0: only at the end).
        eval_episodes: M, the eval env's batch size (one episode per row).
        seed: seeds torch, the training env and the eval env (eval env uses ``seed + 1``).
        progress: show a tqdm progress bar.

    Example:
        >>> cfg = TrainConfig(algo="dqn", total_frames=1000)
        >>> cfg.validate().algo
        'dqn'
        >>> TrainConfig(algo="ppo").validate()
        Traceback (most recent call last):
        ...
        ValueError: TrainConfig.algo must be one of ('qlearning', 'dqn', 'ddpg', 'td3'), got 'ppo'
    """

    algo: str = "dqn"
    baseline: str = "no_distill"
    total_frames: int = 10_000
    frames_per_batch: int = 64
    num_envs: int = 16
    init_random_frames: int = 0
    replay: bool = True
    buffer_size: int = 50_000
    batch_size: int = 64
    utd: int = 1
    lr: float = 1e-3
    gamma: float = 0.99
    eps_init: float = 1.0
    eps_end: float = 0.05
    eps_frames: int = 5_000
    noise_sigma_init: float = 0.5
    noise_sigma_end: float = 0.1
    noise_frames: int = 20_000
    noise: str = "gaussian"
    ou_theta: float = 0.15
    actor_penalty: float = 0.0
    target_update: str = "hard"
    hard_update_period: int = 200
    tau: float = 0.005
    double_dqn: bool = False
    q_init: float = 0.0
    hidden: tuple[int, ...] = field(default_factory=lambda: (64, 64))
    policy_delay: int = 2
    policy_noise: float = 0.2
    noise_clip: float = 0.5
    eval_every: int = 0
    eval_episodes: int = 16
    seed: int = 0
    progress: bool = False

    @property
    def discrete(self) -> bool:
        """Whether the algorithm acts in a discrete action space."""
        return self.algo in _DISCRETE

    def validate(self) -> TrainConfig:
        """Check every field; raise ``ValueError``/``TypeError`` naming the bad one. Returns ``self``."""
        if self.algo not in ALGOS:
            raise ValueError(f"TrainConfig.algo must be one of {ALGOS}, got {self.algo!r}")
        if self.baseline not in BASELINES:
            raise ValueError(f"TrainConfig.baseline must be one of {BASELINES}, got {self.baseline!r}")
        if self.noise not in ("gaussian", "ou"):
            raise ValueError(f"TrainConfig.noise must be 'gaussian' or 'ou', got {self.noise!r}")
        if self.target_update not in ("hard", "soft", "none"):
            raise ValueError(f"TrainConfig.target_update must be 'hard', 'soft' or 'none', got {self.target_update!r}")
        positive = ("total_frames", "frames_per_batch", "num_envs", "buffer_size", "batch_size", "utd",
                    "hard_update_period", "eval_episodes", "policy_delay")
        non_negative = ("init_random_frames", "eps_frames", "noise_frames", "eval_every")
        for name in positive + non_negative:
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int):
                raise TypeError(f"TrainConfig.{name} must be an int, got {type(value).__name__}")
            if value < (1 if name in positive else 0):
                raise ValueError(f"TrainConfig.{name} must be {'>= 1' if name in positive else '>= 0'}, got {value}")
        if self.frames_per_batch % self.num_envs:
            raise ValueError(f"TrainConfig.frames_per_batch ({self.frames_per_batch}) must be a multiple of "
                             f"num_envs ({self.num_envs}): the collector steps all rows together")
        for name in ("lr", "gamma", "eps_init", "eps_end", "noise_sigma_init", "noise_sigma_end", "tau",
                     "policy_noise", "noise_clip", "q_init", "ou_theta", "actor_penalty"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, float)):
                raise TypeError(f"TrainConfig.{name} must be a real number, got {type(value).__name__}")
            if not math.isfinite(value):
                raise ValueError(f"TrainConfig.{name} must be finite, got {value}")
        if isinstance(self.seed, bool) or not isinstance(self.seed, int) or not 0 <= self.seed <= MAX_SEED:
            raise ValueError(f"TrainConfig.seed must be an int in [0, {MAX_SEED}], got {self.seed!r}")
        if not self.lr > 0:
            raise ValueError(f"TrainConfig.lr must be > 0, got {self.lr}")
        for name in ("gamma", "eps_init", "eps_end", "tau"):
            if not 0.0 <= getattr(self, name) <= 1.0:
                raise ValueError(f"TrainConfig.{name} must lie in [0, 1], got {getattr(self, name)}")
        if not self.actor_penalty >= 0:
            raise ValueError(f"TrainConfig.actor_penalty must be >= 0, got {self.actor_penalty}")
        if self.actor_penalty and self.discrete:
            raise ValueError(f"TrainConfig.actor_penalty applies to algo='ddpg'/'td3' only, got algo={self.algo!r}")
        if not self.ou_theta > 0:
            raise ValueError(f"TrainConfig.ou_theta must be > 0, got {self.ou_theta}")
        if self.noise == "ou" and not self.noise_sigma_init > 0:
            raise ValueError(f"TrainConfig.noise_sigma_init must be > 0 with noise='ou', got {self.noise_sigma_init}")
        if not self.hidden or not all(isinstance(h, int) and not isinstance(h, bool) and h > 0 for h in self.hidden):
            raise ValueError(f"TrainConfig.hidden must be a non-empty sequence of positive ints, got {self.hidden!r}")
        if self.double_dqn and self.algo != "dqn":
            raise ValueError(f"TrainConfig.double_dqn applies to algo='dqn' only, got algo={self.algo!r}")
        if self.algo == "qlearning" and self.target_update == "soft":
            raise ValueError("TrainConfig.target_update='soft' is not tabular Q-learning; use 'none' "
                             "(target = online) or 'hard' for algo='qlearning'")
        if self.algo in ("ddpg", "td3") and self.target_update == "none":
            raise ValueError(f"TrainConfig.target_update must be 'soft' or 'hard' for algo={self.algo!r} "
                             "(its loss always keeps target networks), got 'none'")
        return self
