"""The training configuration: what every algorithm shares (:class:`TrainConfig`), and the
ε-greedy fields of the discrete ones. Each algorithm's own node subclasses it in its module
(:mod:`torchrl_automaton.trainers.algorithms`); ``conf/algo/<name>.yaml`` is that node.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from torchrl_automaton.trainers.registry import algorithm

__all__ = ["BASELINES", "MAX_ENV_ROWS", "MAX_SEED", "EpsilonGreedyConfig", "TrainConfig", "check_fields",
           "check_hidden"]

#: the largest seed: numpy's generators take seeds below 2**32, and runs add frame counts to it
MAX_SEED = 2**31 - 1

#: the most rows of one batched env (``num_envs``, ``eval_episodes``): every row's state lives in
#: one set of tensors, so 10⁸ evaluation rows meant an 8 GB allocation after the earlier stages
#: had run; the configs use 16
MAX_ENV_ROWS = 65_536

#: valid :attr:`TrainConfig.baseline` values
BASELINES: tuple[str, ...] = ("distill", "no_distill", "no_automaton", "qas", "crm")


def check_fields(cfg, ints: tuple[str, ...] = (), positive_ints: tuple[str, ...] = (),
                 reals: tuple[str, ...] = (), unit: tuple[str, ...] = ()) -> None:
    """Type and range checks of ``cfg``'s named fields, with errors naming the field."""
    name_of = type(cfg).__name__
    for name in positive_ints + ints:
        value = getattr(cfg, name)
        if isinstance(value, bool) or not isinstance(value, int):
            raise TypeError(f"{name_of}.{name} must be an int, got {type(value).__name__}")
        if value < (1 if name in positive_ints else 0):
            raise ValueError(f"{name_of}.{name} must be {'>= 1' if name in positive_ints else '>= 0'}, got {value}")
    for name in reals + unit:
        value = getattr(cfg, name)
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise TypeError(f"{name_of}.{name} must be a real number, got {type(value).__name__}")
        if not math.isfinite(value):
            raise ValueError(f"{name_of}.{name} must be finite, got {value}")
        if name in unit and not 0.0 <= value <= 1.0:
            raise ValueError(f"{name_of}.{name} must lie in [0, 1], got {value}")


def check_hidden(cfg) -> None:
    if not cfg.hidden or not all(isinstance(h, int) and not isinstance(h, bool) and h > 0 for h in cfg.hidden):
        raise ValueError(f"{type(cfg).__name__}.hidden must be a non-empty sequence of positive ints, got "
                         f"{cfg.hidden!r}")


@dataclass
class TrainConfig:
    """Hyperparameters of :func:`~torchrl_automaton.trainers.train` that every algorithm reads
    (teacher and student alike); an algorithm's config subclasses it with its own fields
    (``QLearningConfig``, ``DQNConfig``, ``DDPGConfig``, ``TD3Config``).

    Frames are env steps summed over the batch (``num_envs`` rows make ``num_envs`` frames per
    env step). After every collection of ``frames_per_batch`` frames (once
    ``init_random_frames`` have been collected) the loop makes ``utd`` gradient steps.

    Attributes:
        algo: the algorithm's registered name (``"qlearning"``, ``"dqn"``, ``"ddpg"``, ``"td3"``);
            each config class has its own.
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
        offline_ratio: the share of every replay batch drawn from the offline dataset's
            transitions (``train(offline_data=...)``; RLPD's symmetric sampling is 0.5), the rest
            from the agent's own replay; 0: its own only. Needs ``replay``.
        offline_episodes: which of the dataset's episodes make the offline data (read by the
            pipeline's student stage): ``"all"`` (RLPD's) or ``"successful"`` (DQfD's
            demonstrations: the episodes that reached the goal).
        pretrain_updates: gradient steps on batches of the offline data alone before the first
            frame is collected (DQfD's pre-training phase; 0: none). Needs ``offline_ratio > 0``.
        lr: learning rate (for ``qlearning`` the tabular α).
        gamma: discount (also the ProductReward's shaping γ in :func:`make_agent_env`).
        target_update: ``"hard"`` (every ``hard_update_period`` gradient steps), ``"soft"``
            (Polyak ``tau``) or ``"none"`` (target = online network; what ``qlearning`` uses).
        eval_every: frames between greedy evaluations (0: only at the end).
        eval_episodes: M, the eval env's batch size (one episode per row); ``num_envs`` and it are
            at most :data:`MAX_ENV_ROWS`.
        seed: seeds torch, the training env and the eval env (eval env uses ``seed + 1``).
        progress: show a tqdm progress bar.

    Example:
        >>> from torchrl_automaton.trainers import DQNConfig
        >>> DQNConfig(total_frames=1000).validate().algo
        'dqn'
        >>> TrainConfig(algo="dqn").validate()
        Traceback (most recent call last):
        ...
        TypeError: TrainConfig holds the fields every algorithm shares; algo='dqn' is configured by DQNConfig
    """

    algo: str = ""
    baseline: str = "no_distill"
    total_frames: int = 10_000
    frames_per_batch: int = 64
    num_envs: int = 16
    init_random_frames: int = 0
    replay: bool = True
    buffer_size: int = 50_000
    batch_size: int = 64
    utd: int = 1
    offline_ratio: float = 0.0
    offline_episodes: str = "all"
    pretrain_updates: int = 0
    lr: float = 1e-3
    gamma: float = 0.99
    target_update: str = "hard"
    hard_update_period: int = 200
    tau: float = 0.005
    eval_every: int = 0
    eval_episodes: int = 16
    seed: int = 0
    progress: bool = False

    @property
    def discrete(self) -> bool:
        """Whether the algorithm acts in a discrete action space."""
        return algorithm(self.algo).discrete

    def validate(self) -> TrainConfig:
        """Check every field; raise ``ValueError``/``TypeError`` naming the bad one. Returns ``self``."""
        spec = algorithm(self.algo, f"{type(self).__name__}.algo")
        if type(self) is not spec.config:
            raise TypeError(f"{type(self).__name__} holds the fields every algorithm shares; algo={self.algo!r} is "
                            f"configured by {spec.config.__name__}")
        if self.baseline not in BASELINES:
            raise ValueError(f"TrainConfig.baseline must be one of {BASELINES}, got {self.baseline!r}")
        if self.target_update not in ("hard", "soft", "none"):
            raise ValueError(f"TrainConfig.target_update must be 'hard', 'soft' or 'none', got {self.target_update!r}")
        check_fields(self, ints=("init_random_frames", "eval_every", "pretrain_updates"),
                     positive_ints=("total_frames", "frames_per_batch", "num_envs", "buffer_size", "batch_size", "utd",
                                    "hard_update_period", "eval_episodes"),
                     reals=("lr",), unit=("gamma", "tau", "offline_ratio"))
        if self.offline_ratio and not (self.replay and self.offline_ratio < 1):
            raise ValueError(f"TrainConfig.offline_ratio={self.offline_ratio} draws that share of each replay batch "
                             "from the offline data: it needs replay=true and a ratio below 1 (the agent's own share)")
        if self.offline_episodes not in ("all", "successful"):
            raise ValueError(f"TrainConfig.offline_episodes must be 'all' or 'successful', got "
                             f"{self.offline_episodes!r}")
        for name, default in (("offline_episodes", "all"), ("pretrain_updates", 0)):
            if getattr(self, name) != default and not self.offline_ratio:
                raise ValueError(f"TrainConfig.{name}={getattr(self, name)!r} is about the offline data, which "
                                 "offline_ratio=0 does not replay: set offline_ratio > 0")
        for name in ("num_envs", "eval_episodes"):
            if getattr(self, name) > MAX_ENV_ROWS:
                raise ValueError(f"{type(self).__name__}.{name} must be at most MAX_ENV_ROWS={MAX_ENV_ROWS:,} (the "
                                 f"rows of one batched env), got {getattr(self, name):,}")
        if self.frames_per_batch % self.num_envs:
            raise ValueError(f"TrainConfig.frames_per_batch ({self.frames_per_batch}) must be a multiple of "
                             f"num_envs ({self.num_envs}): the collector steps all rows together")
        if isinstance(self.seed, bool) or not isinstance(self.seed, int) or not 0 <= self.seed <= MAX_SEED:
            raise ValueError(f"TrainConfig.seed must be an int in [0, {MAX_SEED}], got {self.seed!r}")
        if not self.lr > 0:
            raise ValueError(f"TrainConfig.lr must be > 0, got {self.lr}")
        return self


@dataclass
class EpsilonGreedyConfig(TrainConfig):
    """The discrete algorithms' ε-greedy exploration: ε anneals linearly from ``eps_init`` to
    ``eps_end`` over ``eps_frames`` frames."""

    eps_init: float = 1.0
    eps_end: float = 0.05
    eps_frames: int = 5_000

    def validate(self) -> EpsilonGreedyConfig:
        super().validate()
        check_fields(self, ints=("eps_frames",), unit=("eps_init", "eps_end"))
        return self
