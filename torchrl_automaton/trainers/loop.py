"""One training loop for teacher and student, tabular and deep, every baseline.

``Collector`` over a batched env → (CRM relabelling) → ``TensorDictReplayBuffer(LazyTensorStorage)``
→ ``utd`` gradient steps of the agent's TorchRL loss → target update → exploration annealing,
with a periodic greedy evaluation on a separate M-row env.
"""

from __future__ import annotations

import os
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import torch
from tensordict import TensorDictBase
from tensordict.nn import TensorDictModuleBase
from torchrl.collectors import Collector
from torchrl.data import LazyTensorStorage, TensorDictReplayBuffer
from torchrl.envs import EnvBase, ExplorationType, InitTracker, TransformedEnv, set_exploration_type
from torchrl.modules import AdditiveGaussianModule, EGreedyModule, OrnsteinUhlenbeckProcessModule
from torchrl.objectives import LossModule

from torchrl_automaton.trainers.baselines import (
    counterfactual_transitions,
    find_automaton_transform,
    reward_transforms_after,
)
from torchrl_automaton.trainers.builders import Agent, build_agent
from torchrl_automaton.trainers.checkpoint import CheckpointLog, load_checkpoint, restore_checkpoint, save_checkpoint
from torchrl_automaton.trainers.config import TrainConfig
from torchrl_automaton.trainers.offline_replay import OFFLINE_FLAG, check_offline_transitions

__all__ = ["EVAL_METRICS", "TrainResult", "evaluate", "evaluate_blocks", "train"]

#: the entries of an evaluation record (besides ``frames`` and ``grad_steps``)
EVAL_METRICS: tuple[str, ...] = ("success_rate", "reward_per_episode", "steps_per_episode", "reward_per_step")


@dataclass
class TrainResult:
    """What :func:`train` returns.

    Attributes:
        agent: the trained :class:`~torchrl_automaton.trainers.Agent`.
        metrics: one dict per evaluation: ``frames``, ``grad_steps`` and :data:`EVAL_METRICS`
            (deterministic for a seed; wall time is kept apart in ``seconds``).
        frames: env frames collected; grad_steps: gradient steps taken.
        replay_buffer: the last ``cfg.buffer_size`` collected transitions (the teacher's
            experience, for ``AutomatonQ.from_experience``; with CRM, counterfactuals included),
            filled with ``replay=False`` too; ``None`` when ``train(keep_experience=False)``
            kept none (and for a seed batch).
        seconds: wall-clock time of the run.
    """

    agent: Agent
    metrics: list[dict[str, float]] = field(default_factory=list)
    frames: int = 0
    grad_steps: int = 0
    replay_buffer: TensorDictReplayBuffer | None = None
    seconds: float = 0.0

    @property
    def final(self) -> dict[str, float]:
        """The last evaluation record."""
        if not self.metrics:
            raise ValueError("this TrainResult holds no evaluation record")
        return self.metrics[-1]


# The annealed buffer (value, initial, final) of each exploration module the builders make.
_ANNEALED = {EGreedyModule: ("eps", "eps_init", "eps_end"),
             OrnsteinUhlenbeckProcessModule: ("eps", "eps_init", "eps_end"),
             AdditiveGaussianModule: ("sigma", "sigma_init", "sigma_end")}


def anneal(exploration: torch.nn.Module, frames: int) -> None:
    """``exploration.step(frames)`` with the same float32 result, without its per-frame tensor ops.

    TorchRL's modules repeat ``x ← max(x_end, x − (x_init − x_end) / N)`` once per frame as
    tensor operations (~20 µs each, over a millisecond per 64-frame batch). The decrement is
    non-negative, so the sequence only falls: the clamp at ``x_end`` acts at the end or not at
    all, and the ``frames`` float32 subtractions are one ``np.subtract.accumulate``, the same
    IEEE operations in the same order (bit for bit, tested). A module of another type, or off
    the CPU, is stepped as it is.
    """
    names = _ANNEALED.get(type(exploration))
    value = getattr(exploration, names[0]) if names is not None else None
    initial, final = (getattr(exploration, n) for n in names[1:]) if names is not None else (None, None)
    if (value is None or value.device.type != "cpu" or not exploration.annealing_num_steps > 0
            or not value.dtype == initial.dtype == final.dtype or frames < 1):
        exploration.step(frames)  # also raises TorchRL's own error for annealing_num_steps <= 0
        return
    # The decrement is computed by the very expression TorchRL uses, so it is the same float32.
    decrement = ((initial - final) / exploration.annealing_num_steps).numpy()
    if decrement < 0:  # a rising schedule is clamped at every step: not this recursion
        exploration.step(frames)
        return
    steps = np.full(frames + 1, decrement, dtype=decrement.dtype)
    steps[0] = value.detach().numpy()
    last = np.subtract.accumulate(steps)[-1]
    value.data.fill_(float(max(last, final.numpy())))


def _time_limit(env: EnvBase) -> int | None:
    while True:
        limit = getattr(env, "time_limit", None)
        if isinstance(limit, int):
            return limit
        if not isinstance(env, TransformedEnv):
            return None
        env = env.base_env


@torch.no_grad()
def evaluate(env: EnvBase, policy: TensorDictModuleBase | Callable[[TensorDictBase], TensorDictBase],
             max_steps: int | None = None, reward_key: str | None = None) -> dict[str, float]:
    """Greedy evaluation: one episode per row of the batched ``env`` (M rows = M episodes).

    Reads ``("next", "success")`` at each episode's last step (absent: the episode ending in an
    accepting automaton state if the env has an AutomatonTransform, as in a surrogate, else
    failure) and
    the *true task reward* ``("next", "env_reward")`` if present (an env ⊗ DFA keeps the env's
    reward there) else ``("next", "reward")``. Returns the means over the M episodes of
    ``success_rate``, ``reward_per_episode``, ``steps_per_episode`` and ``reward_per_step``
    (each episode's reward divided by its length). An episode still running after
    ``max_steps`` (default: the env's ``time_limit``) ends there, unsuccessful. ``reward_key``
    overrides the reward read (e.g. ``"reward"``: the product reward, for a surrogate whose own
    reward is always 0).

    Example:
        >>> import torch
        >>> from torchrl_automaton.envs import make_env
        >>> env = make_env("dungeon_quest", role="teacher", batch_size=[3])
        >>> up = lambda td: td.set("action", torch.zeros(3, dtype=torch.long))  # bumps the wall
        >>> evaluate(env, up)
        {'success_rate': 0.0, 'reward_per_episode': 0.0, 'steps_per_episode': 50.0, 'reward_per_step': 0.0}
    """
    return evaluate_blocks(env, policy, 1, max_steps, reward_key)[0]


@torch.no_grad()
def evaluate_blocks(env: EnvBase, policy: TensorDictModuleBase | Callable[[TensorDictBase], TensorDictBase],
                    blocks: int, max_steps: int | None = None, reward_key: str | None = None) -> list[dict[str, float]]:
    """:func:`evaluate` of each of ``blocks`` equal blocks of rows (a seed batch's seeds), in order.

    Each block's figures are computed from its own rows exactly as :func:`evaluate` computes
    them on an env of those rows alone.
    """
    if not isinstance(env, EnvBase) or env.batch_dims != 1:
        raise ValueError(f"evaluate needs a batched EnvBase with batch_size [M], got "
                         f"{getattr(env, 'batch_size', type(env).__name__)}")
    if isinstance(blocks, bool) or not isinstance(blocks, int) or blocks < 1 or env.batch_size[0] % blocks:
        raise ValueError(f"blocks must be a positive int dividing the env's {env.batch_size[0]} rows, got {blocks!r}")
    max_steps = _time_limit(env) if max_steps is None else max_steps
    if not isinstance(max_steps, int) or max_steps < 1:
        raise ValueError(f"max_steps must be a positive int (the env has no time_limit attribute), got {max_steps!r}")
    with set_exploration_type(ExplorationType.DETERMINISTIC):
        rollout = env.rollout(max_steps, policy, break_when_any_done=False)
    nxt = rollout.get("next")
    M = env.batch_size[0]
    done = nxt.get("done").reshape(M, -1)
    # Rows are reset inside the rollout; only each row's first episode counts.
    ended_before = done.long().cumsum(1) - done.long()
    in_episode = ended_before == 0
    if reward_key is None:
        reward_key = "env_reward" if "env_reward" in nxt else "reward"
    elif reward_key not in nxt:
        raise ValueError(f"reward_key {reward_key!r} is not in the rollout's 'next' entries {sorted(nxt.keys())}")
    # float64 means: 9 successes in 10 episodes is 0.9, not float32(0.9) = 0.8999999761581421
    # (which a "≥ 90% success" threshold would miss).
    reward = nxt.get(reward_key).reshape(M, -1).double()
    steps = in_episode.sum(1).double()
    returns = (reward * in_episode).sum(1)
    success = nxt.get("success", None)
    automaton = find_automaton_transform(env)
    if success is None and automaton is not None:
        # A surrogate has no ground truth: success is the episode ending in an accepting ω.
        success = automaton.dfa.accepting[nxt.get(automaton.tensor_keys.automaton_state).reshape(M, -1)]
    if success is None:
        succeeded = torch.zeros(M, dtype=torch.bool)
    else:
        succeeded = (success.reshape(M, -1) & done & in_episode).any(1)
    per_step = returns / steps
    rows = M // blocks
    # One contiguous [M / blocks] slice per block: the same reductions as on that block alone.
    return [{"success_rate": float(succeeded[b].double().mean()), "reward_per_episode": float(returns[b].mean()),
             "steps_per_episode": float(steps[b].mean()), "reward_per_step": float(per_step[b].mean())}
            for b in (slice(k * rows, (k + 1) * rows) for k in range(blocks))]


def train(
    env: EnvBase | Callable[[int, int], EnvBase],
    cfg: TrainConfig,
    *,
    eval_env: EnvBase | None = None,
    agent: Agent | None = None,
    loss_cls: type[LossModule] | None = None,
    loss_kwargs: dict[str, Any] | None = None,
    logger: Any = None,
    eval_reward_key: str | None = None,
    checkpoint_path: str | os.PathLike | None = None,
    checkpoint_every: int = 0,
    resume: bool = False,
    checkpoint_identity: dict[str, str] | None = None,
    checkpoint_log: CheckpointLog | None = None,
    description: str | None = None,
    keep_experience: bool = True,
    on_batch: Callable[[TensorDictBase], bool | None] | None = None,
    evaluations: bool = True,
    random_start_env: EnvBase | None = None,
    offline_data: TensorDictBase | None = None,
) -> TrainResult:
    """Train ``cfg.algo`` on ``env`` and evaluate it greedily on ``eval_env``.

    Args:
        env: the agent's env with ``batch_size=[cfg.num_envs]`` (already wrapped for the
            baseline, see :func:`~torchrl_automaton.trainers.make_agent_env`), or a factory
            ``env_fn(batch_size, seed) -> EnvBase`` from which the loop builds the training env
            (``num_envs`` rows, ``cfg.seed``) and the eval env (``cfg.eval_episodes`` rows,
            ``cfg.seed + 1``).
        cfg: the configuration (validated).
        eval_env: the M-row eval env (required when ``env`` is an env instance).
        agent: a prebuilt agent; by default :func:`~torchrl_automaton.trainers.build_agent`
            builds one after seeding torch with ``cfg.seed``.
        loss_cls, loss_kwargs: passed to ``build_agent`` (e.g. ``DistillationDQNLoss`` and
            ``{"automaton_q": q, "rho": 0.99}``); ``cfg.baseline="distill"`` requires them.
        logger: a ``torchrl.record.loggers`` logger (e.g. ``CSVLogger``); every metric is logged
            with ``log_scalar(name, value, step=frames)``.
        eval_reward_key: the reward :func:`evaluate` reads (default: ``env_reward``, else ``reward``).
        checkpoint_path: where the resumable state is written (see
            :mod:`~torchrl_automaton.trainers.checkpoint`): every ``checkpoint_every`` frames
            (0: only at the end), always after a whole collection batch and its updates.
        resume: continue from ``checkpoint_path`` if it exists (a fresh run otherwise). The
            checkpoint's frame and gradient-step counts, evaluation records, networks,
            optimizers, exploration schedule, replay buffer (if kept) and torch RNG state are restored and
            the collector runs the remaining ``total_frames - frames``: no frame is counted twice
            or lost. The env restarts its episodes at the checkpoint (reseeded with
            ``cfg.seed + frames``), so a resumed run is reproducible for a given kill point but
            not bit-identical to an uninterrupted one.
        checkpoint_identity: what the run is trained from (strings), stored in each checkpoint;
            resume refuses a checkpoint saved with another.
        checkpoint_log: told each checkpoint's SHA-256 before and after it is written
            (:class:`~torchrl_automaton.trainers.checkpoint.CheckpointLog`).
        description: the progress bar's label.
        keep_experience: keep the last ``cfg.buffer_size`` collected transitions in
            ``result.replay_buffer`` (a teacher's experience, for
            :meth:`~torchrl_automaton.objectives.AutomatonQ.from_experience`). ``False`` keeps
            none when nothing samples them (``replay=False``): ``result.replay_buffer`` is
            ``None`` and the copy of every frame is saved. A replay agent always keeps its buffer.
        on_batch: called with each collected batch ``[num_envs, T]`` as the collector returns
            it (before CRM relabelling and the updates): how the bidirectional loop
            (:mod:`~torchrl_automaton.pipeline.rounds`) sees the student's episodes. If it
            returns ``True``, training ends after that batch's updates (``result.frames`` says
            where).
        evaluations: ``False``: no greedy evaluation at all (``result.metrics`` stays empty and
            ``eval_env`` may be ``None``), for a caller that evaluates on its own schedule.
        random_start_env: a second batched eval env whose rows start anywhere (e.g. built with
            ``random_start=True``): each evaluation also runs one greedy episode per row there and
            records their success as ``random_start_success_rate``. On a deterministic map the
            ``eval_env`` episodes from its one start are one trajectory repeated; these are not.
        offline_data: a flat TensorDict ``[N]`` of transitions in ``env``'s format
            (:func:`~torchrl_automaton.trainers.offline_transitions`): each replay batch draws
            ``round(cfg.offline_ratio · batch_size)`` of its rows from it (required exactly when
            ``cfg.offline_ratio > 0``), flagged ``"offline"`` (bool per row: what
            :class:`~torchrl_automaton.objectives.LargeMarginDQNLoss` reads as demonstrations).
            A fresh run first makes ``cfg.pretrain_updates`` gradient steps on whole batches of
            it (DQfD's pre-training); the first evaluation comes after them.

    Evaluation happens before training, every ``cfg.eval_every`` frames and at the end.
    With the same seed (and a fresh env from the factory or an identically seeded env), the
    metrics are identical.

    Example:
        >>> import torch
        >>> from torchrl_automaton.envs import make_env
        >>> from torchrl_automaton.trainers import QLearningConfig, make_agent_env, train
        >>> cfg = QLearningConfig(target_update="none", replay=False, batch_size=1,
        ...                   lr=0.5, total_frames=64, frames_per_batch=16, num_envs=4, eval_episodes=2)
        >>> def env_fn(batch_size, seed):
        ...     base = make_env("dungeon_quest", role="teacher", batch_size=[batch_size], seed=seed)
        ...     return make_agent_env(base, cfg, base.task_dfa())
        >>> result = train(env_fn, cfg)
        >>> result.frames, result.grad_steps, sorted(result.final)[:2]
        (64, 64, ['frames', 'grad_steps'])
    """
    if not isinstance(cfg, TrainConfig):
        raise TypeError(f"cfg must be a TrainConfig, got {type(cfg).__name__}")
    cfg.validate()
    torch.manual_seed(cfg.seed)
    if not isinstance(evaluations, bool):
        raise TypeError(f"evaluations must be a bool, got {type(evaluations).__name__}")
    if isinstance(env, EnvBase):
        if eval_env is None and evaluations:
            raise ValueError("eval_env is required when env is an env instance (pass a factory "
                             "env_fn(batch_size, seed) to have both built)")
    elif callable(env):
        env_fn = env
        env = env_fn(cfg.num_envs, cfg.seed)
        if eval_env is None:
            eval_env = env_fn(cfg.eval_episodes, cfg.seed + 1)
    else:
        raise TypeError(f"env must be an EnvBase or a factory env_fn(batch_size, seed), got {type(env).__name__}")
    if not cfg.discrete and cfg.noise == "ou" and "is_init" not in env.observation_spec.keys():
        env = TransformedEnv(env, InitTracker())  # OU restarts its process where an episode starts
    if tuple(env.batch_size) != (cfg.num_envs,):
        raise ValueError(f"env.batch_size must be [cfg.num_envs] = [{cfg.num_envs}], got {list(env.batch_size)}")
    if evaluations and (not isinstance(eval_env, EnvBase) or eval_env.batch_dims != 1):
        raise ValueError(f"eval_env must be a batched EnvBase [M], got {getattr(eval_env, 'batch_size', eval_env)}")
    if random_start_env is not None and (not isinstance(random_start_env, EnvBase) or random_start_env.batch_dims != 1):
        raise ValueError(f"random_start_env must be a batched EnvBase [M] or None, got "
                         f"{getattr(random_start_env, 'batch_size', type(random_start_env).__name__)}")
    if cfg.baseline == "distill" and loss_cls is None and agent is None:
        raise ValueError("baseline 'distill' needs the distillation loss: pass loss_cls (e.g. "
                         "DistillationDQNLoss) and loss_kwargs={'automaton_q': ..., 'rho': ...}")
    automaton, crm_rewards, copies = automaton_parts(env, cfg)
    offline = _offline_buffer(offline_data, env, cfg)
    if agent is None:
        agent = build_agent(env, cfg, loss_cls=loss_cls, loss_kwargs=loss_kwargs)
    elif not isinstance(agent, Agent):
        raise TypeError(f"agent must be a trainers.Agent, got {type(agent).__name__}")
    if offline is not None:
        unread = [k for key in agent.in_keys for k in (key, ("next", key)) if k not in offline[1]]
        if unread:
            raise ValueError(f"offline_data lacks {unread}, which the agent reads")

    if checkpoint_every and checkpoint_path is None:
        raise ValueError("checkpoint_every needs a checkpoint_path")
    if resume and checkpoint_path is None:
        raise ValueError("resume=True needs the checkpoint_path to resume from")
    if isinstance(checkpoint_every, bool) or not isinstance(checkpoint_every, int) or checkpoint_every < 0:
        raise ValueError(f"checkpoint_every must be an int >= 0, got {checkpoint_every!r}")
    if not isinstance(keep_experience, bool):
        raise TypeError(f"keep_experience must be a bool, got {type(keep_experience).__name__}")
    if on_batch is not None and not callable(on_batch):
        raise TypeError(f"on_batch must be callable on a collected batch, got {type(on_batch).__name__}")
    # With CRM every real frame becomes |Ω| stored transitions; the buffer holds as many real steps.
    # Without replay a kept buffer is the agent's experience (a teacher's, for
    # AutomatonQ.from_experience), only never sampled.
    own_rows = cfg.batch_size if offline is None else cfg.batch_size - offline[0].batch_size
    buffer = (TensorDictReplayBuffer(storage=LazyTensorStorage(cfg.buffer_size * copies), batch_size=own_rows)
              if cfg.replay or keep_experience else None)
    result = TrainResult(agent=agent, replay_buffer=buffer)
    counters = None
    if resume and os.path.exists(checkpoint_path):
        counters = restore_checkpoint(load_checkpoint(checkpoint_path), cfg, agent, buffer, checkpoint_identity)
        result.frames, result.grad_steps = counters["frames"], counters["grad_steps"]
        result.metrics = list(counters["metrics"])
        env.set_seed(cfg.seed + result.frames)

    def save(last_eval: int) -> None:
        save_checkpoint(checkpoint_path, cfg, agent, buffer, {
            "frames": result.frames, "grad_steps": result.grad_steps, "metrics": result.metrics,
            "last_eval": last_eval}, checkpoint_identity, checkpoint_log)

    if counters is None and cfg.pretrain_updates:
        _pretrain(agent, offline, cfg, result)
    _learn(env, eval_env, cfg, agent, [result], automaton, crm_rewards, copies, buffer=buffer, loggers=[logger],
           eval_reward_key=eval_reward_key, description=description,
           last_eval=counters["last_eval"] if counters is not None else None,
           save=save if checkpoint_path is not None else None, checkpoint_every=checkpoint_every,
           on_batch=on_batch, evaluations=evaluations, random_start_env=random_start_env, offline=offline)
    return result


def _pretrain(agent: Agent, offline, cfg: TrainConfig, result: TrainResult) -> None:
    """DQfD's pre-training: ``cfg.pretrain_updates`` gradient steps on the offline data alone."""
    buffer, keys = offline
    flag = torch.ones(cfg.batch_size, dtype=torch.bool)
    for _ in range(cfg.pretrain_updates):
        batch = buffer.sample(cfg.batch_size).select(*keys)
        batch.set(OFFLINE_FLAG, flag)
        agent.update(batch, result.grad_steps)
        result.grad_steps += 1


def _offline_buffer(offline_data: TensorDictBase | None, env: EnvBase, cfg: TrainConfig):
    """``(buffer of the offline transitions, the keys both replays share)``, or ``None``."""
    if (offline_data is None) != (not cfg.offline_ratio):
        raise ValueError(f"offline_data is given exactly when cfg.offline_ratio > 0; got offline_ratio="
                         f"{cfg.offline_ratio} and {'no ' if offline_data is None else ''}offline_data")
    if offline_data is None:
        return None
    if cfg.baseline == "crm":
        raise ValueError("offline_data with baseline 'crm': the offline transitions carry no counterfactuals "
                         "(use baseline 'no_distill', or offline_ratio=0)")
    keys = check_offline_transitions(offline_data, env)
    size = round(cfg.offline_ratio * cfg.batch_size)
    if not 0 < size < cfg.batch_size:
        raise ValueError(f"offline_ratio={cfg.offline_ratio} of batch_size={cfg.batch_size} leaves {size} offline rows "
                         "per batch: each replay must give at least one")
    data = offline_data.select(*keys)
    buffer = TensorDictReplayBuffer(storage=LazyTensorStorage(data.shape[0]), batch_size=size)
    buffer.extend(data)
    return buffer, keys


def automaton_parts(env: EnvBase, cfg: TrainConfig):
    """The env's ``AutomatonTransform``, the reward transforms CRM recomputes on each counterfactual
    row (advice after the automaton), and how many stored rows a real frame makes (|Ω| with CRM)."""
    automaton = find_automaton_transform(env)
    if cfg.baseline != "crm":
        return automaton, [], 1
    if automaton is None:
        raise ValueError("baseline 'crm' needs an env wrapped in AutomatonTransform (see make_agent_env)")
    return automaton, reward_transforms_after(env, automaton), automaton.num_states


def _learn(env: EnvBase, eval_env: EnvBase, cfg: TrainConfig, agent: Agent, results: list[TrainResult],
           automaton, crm_rewards, copies: int, *, buffer: TensorDictReplayBuffer | None, loggers: list,
           eval_reward_key: str | None, description: str | None, last_eval: int | None,
           save: Callable[[int], None] | None, checkpoint_every: int,
           on_batch: Callable[[TensorDictBase], bool | None] | None = None, evaluations: bool = True,
           random_start_env: EnvBase | None = None, offline=None) -> None:
    """Collect, learn and evaluate until ``cfg.total_frames``: the loop of :func:`train` and of
    :func:`~torchrl_automaton.trainers.train_seeds`, whose env rows, evaluation rows and
    ``results`` are ``len(results)`` blocks, one per seed (frames, gradient steps and
    evaluations are counted per seed). ``last_eval``: the resumed run's last evaluation
    (``None``: a fresh run, evaluated before training); ``save(last_eval)`` writes the checkpoint."""
    blocks = len(results)
    if blocks > 1 and (cfg.replay or cfg.init_random_frames):
        raise ValueError("a seed batch samples no replay and draws no random frames: its seeds would share them")
    first = results[0]
    remaining = cfg.total_frames - first.frames
    resumed = last_eval is not None
    last_eval = last_eval or 0
    last_checkpoint = first.frames
    if offline is not None:  # the offline rows come last in each batch, after the buffer's own
        flag = torch.arange(cfg.batch_size) >= buffer.batch_size
    bar = None
    loss_ema = float("nan")

    def record() -> None:
        if not evaluations:
            return
        rows = evaluate_blocks(eval_env, agent.policy, blocks, reward_key=eval_reward_key)
        anywhere = ([{}] * blocks if random_start_env is None else
                    [{"random_start_success_rate": row["success_rate"]}
                     for row in evaluate_blocks(random_start_env, agent.policy, blocks, reward_key=eval_reward_key)])
        for result, row, more, logger in zip(results, rows, anywhere, loggers):
            row = {"frames": result.frames, "grad_steps": result.grad_steps, **row, **more}
            result.metrics.append(row)
            if logger is not None:
                for name, value in row.items():
                    if name != "frames":
                        logger.log_scalar(name, value, step=result.frames)
        if bar is not None:
            success = sum(row["success_rate"] for row in rows) / blocks
            bar.set_postfix(success=f"{success:.2f}", loss=f"{loss_ema:.3g}", refresh=False)

    if cfg.progress:
        from tqdm.auto import tqdm

        bar = tqdm(total=cfg.total_frames, initial=first.frames, unit="frame", desc=description)
    start = time.perf_counter()
    if not resumed:
        record()
    collector = None
    if remaining > 0:
        collector = Collector(env, agent.exploration_policy, frames_per_batch=cfg.frames_per_batch * blocks,
                              total_frames=remaining * blocks,
                              init_random_frames=max(cfg.init_random_frames - first.frames, 0),
                              # The policies are stateless: they need no InitTracker on the env.
                              auto_register_policy_transforms=False,
                              # Nothing reads ("collector", "traj_ids"); tracking them copies it every step.
                              track_traj_ids=False)
    try:
        for data in collector or ():
            frames = data.numel() // blocks
            stop = on_batch is not None and on_batch(data) is True
            for result in results:
                result.frames += frames
            flat = data.reshape(-1)
            if cfg.baseline == "crm":
                flat = counterfactual_transitions(flat, automaton, crm_rewards)
            learning = first.frames > cfg.init_random_frames
            if buffer is not None:
                buffer.extend(flat)
            losses = []
            if cfg.replay:
                if learning and len(buffer) >= buffer.batch_size:
                    for _ in range(cfg.utd):
                        if offline is None:
                            sample = buffer.sample()
                        else:
                            sample = torch.cat([buffer.sample().select(*offline[1]),
                                                offline[0].sample().select(*offline[1])])
                            sample.set(OFFLINE_FLAG, flag)
                        losses.append(agent.update(sample, first.grad_steps))
                        first.grad_steps += 1
            elif learning:
                # Chunks in collection order: with batch_size=1 this is online Q-learning. CRM's
                # |Ω| copies of a real transition touch distinct (s, ω̃, a) entries, so they share
                # a chunk: with the tabular summed loss, one synchronous update per real transition.
                online = flat if copies == 1 else flat.reshape(copies, -1).transpose(0, 1).reshape(-1)
                # A seed batch: chunk c of every seed in one update (their entries are disjoint). A
                # batch whose seeds fit one chunk each is that chunk, not split (a split copies every entry).
                size = cfg.batch_size * copies
                chunks = ([online] if online.shape[0] <= size * blocks
                          else [c.reshape(-1) for c in online.reshape(blocks, -1).split(size, 1)])
                for _ in range(cfg.utd):
                    for chunk in chunks:
                        losses.append(agent.update(chunk, first.grad_steps))
                        for result in results:
                            result.grad_steps += 1
            if losses:
                mean = sum(losses) / len(losses)
                loss_ema = mean if loss_ema != loss_ema else 0.9 * loss_ema + 0.1 * mean
            anneal(agent.exploration, frames)
            # No update_policy_weights_(): this one-process collector acts with the agent's own
            # modules, so it already reads the weights the updates wrote (a no-op that costs ~3%).
            if bar is not None:
                bar.update(frames)
            if cfg.eval_every and first.frames - last_eval >= cfg.eval_every:
                last_eval = first.frames
                record()
            if save is not None and checkpoint_every and first.frames - last_checkpoint >= checkpoint_every:
                last_checkpoint = first.frames
                save(last_eval)
            if stop:
                break
    finally:
        if collector is not None:
            collector.shutdown()
        if bar is not None:
            bar.close()
    if evaluations and first.metrics[-1]["frames"] != first.frames:
        record()
    if save is not None:
        save(last_eval)
    seconds = time.perf_counter() - start
    for result in results:
        result.seconds = seconds
