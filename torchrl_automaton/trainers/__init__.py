"""One training loop for teacher and student (paper §4.3), per-algorithm builders, baselines.

``train(env_fn, cfg)`` runs ``Collector`` → replay buffer → TorchRL loss (``DQNLoss`` for
tabular Q-learning and DQN, ``DDPGLoss``, ``TD3Loss``, or a distillation subclass passed as
``loss_cls``) with a periodic greedy evaluation (success rate, reward per episode, steps per
episode, reward per step against env frames), atomic checkpoints and ``resume=True``
(:mod:`~torchrl_automaton.trainers.checkpoint`). See ``docs/training.md``.

Example:
    >>> from torchrl_automaton.envs import make_env
    >>> from torchrl_automaton.trainers import DQNConfig, make_agent_env, train
    >>> cfg = DQNConfig(total_frames=32, frames_per_batch=16, num_envs=4,
    ...                   batch_size=8, eval_episodes=2)
    >>> env_fn = lambda n, seed: make_agent_env(
    ...     make_env("dungeon_quest", role="teacher", batch_size=[n], seed=seed), cfg,
    ...     make_env("dungeon_quest").task_dfa())
    >>> train(env_fn, cfg).frames
    32
"""

from torchrl_automaton.trainers.algorithms import DDPGConfig, DQNConfig, QLearningConfig, TD3Config
from torchrl_automaton.trainers.algorithms.qlearning import TabularQ
from torchrl_automaton.trainers.baselines import (
    AUTOMATON_BASELINES,
    counterfactual_transitions,
    find_automaton_transform,
    find_product_reward,
    make_agent_env,
)
from torchrl_automaton.trainers.builders import Agent, ConcatMLP, agent_in_keys, build_agent
from torchrl_automaton.trainers.checkpoint import CheckpointLog, load_checkpoint
from torchrl_automaton.trainers.config import BASELINES, EpsilonGreedyConfig, TrainConfig
from torchrl_automaton.trainers.loop import EVAL_METRICS, TrainResult, evaluate, evaluate_blocks, train
from torchrl_automaton.trainers.offline_replay import offline_transitions
from torchrl_automaton.trainers.registry import (
    Algorithm,
    TeacherStart,
    algorithm,
    register_algorithm,
    registered_algorithms,
)
from torchrl_automaton.trainers.seed_batch import seed_batch_refusal, train_seeds
from torchrl_automaton.trainers.teacher_file import TeacherFile

__all__ = [
    "AUTOMATON_BASELINES",
    "BASELINES",
    "EVAL_METRICS",
    "Agent",
    "Algorithm",
    "CheckpointLog",
    "ConcatMLP",
    "DDPGConfig",
    "DQNConfig",
    "EpsilonGreedyConfig",
    "QLearningConfig",
    "TD3Config",
    "TabularQ",
    "TeacherFile",
    "TeacherStart",
    "TrainConfig",
    "TrainResult",
    "agent_in_keys",
    "algorithm",
    "build_agent",
    "counterfactual_transitions",
    "evaluate",
    "evaluate_blocks",
    "find_automaton_transform",
    "find_product_reward",
    "load_checkpoint",
    "offline_transitions",
    "make_agent_env",
    "register_algorithm",
    "registered_algorithms",
    "seed_batch_refusal",
    "train",
    "train_seeds",
]
