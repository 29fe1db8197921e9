"""K seeds of one tabular configuration in one loop: ``train_seeds``.

The K seeds share one env of ``K·N`` training rows and one of ``K·M`` evaluation rows (a
:class:`~torchrl_automaton.transforms.SeedBlock` tells each row's seed), and one table
``[K, S, Ω, A]`` (the ``seed_block`` entry is its first index), so a step of the env, of the
policy and of the table update serves all K at the cost of about one. Each seed's results are
those of its own single run, bit for bit (tested), because nothing random is shared:

* seed k's exploration draws its coins and random actions from its own ``torch.Generator``,
  seeded with k as :func:`~torchrl_automaton.trainers.train` seeds torch's global one;
* the env must draw no random numbers (a grid with its fixed start: checked before training);
* seed k's transitions only touch block k of the table, and the table update of a chunk holds
  chunk c of every seed, which is what each single run updates at that point;
* the paper's distillation (``DistillationDQNLoss``) reads K stacked teacher tables
  ``Q_avg [K·Ω, Σ]`` and counts η there, at the row's ``k·|Ω| + ω`` (``SeedBlock``'s
  ``seed_automaton_state``): each seed's blend and η are its own.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

import torch
from torchrl.envs import EnvBase, TransformedEnv
from torchrl.objectives import DQNLoss

from torchrl_automaton.labelled_env import LabelledEnv
from torchrl_automaton.objectives import AutomatonQ, DistillationDQNLoss
from torchrl_automaton.trainers.algorithms.qlearning import QLearningConfig, TableAgent, TableExplorationPolicy
from torchrl_automaton.trainers.builders import check_keys
from torchrl_automaton.trainers.loop import TrainResult, _learn, automaton_parts
from torchrl_automaton.trainers.registry import algorithm
from torchrl_automaton.transforms import SeedBlock

__all__ = ["seed_batch_refusal", "train_seeds"]

SEED_KEY = "seed_block"


def seed_batch_refusal(cfg: QLearningConfig, agent, env: EnvBase | None = None) -> str | None:
    """Why ``agent`` (built for ``cfg``) cannot train in a seed batch, or ``None`` if it can.
    With ``env``, also whether that env draws random numbers (a reset and a step are taken)."""
    if not isinstance(cfg, QLearningConfig) or not isinstance(agent, TableAgent):
        return "only tabular Q-learning runs as a seed batch"
    if type(agent.loss) not in (DQNLoss, DistillationDQNLoss):
        return f"its loss is a {type(agent.loss).__name__}, not DQNLoss or DistillationDQNLoss"
    if cfg.replay:
        return "replay=true samples from one shared buffer"
    if cfg.target_update != "none":
        return f"target_update={cfg.target_update!r} keeps a target copy per run"
    if cfg.init_random_frames:
        return "init_random_frames draws from torch's global generator"
    if not isinstance(agent.exploration_policy, TableExplorationPolicy):
        return "a one-hot action space explores through EGreedyModule"
    if env is not None and not _draws_nothing(env):
        return "its env draws random numbers (its seeds would share one stream)"
    return None


def _draws_nothing(env: EnvBase, steps: int = 8) -> bool:
    """Whether a reset and ``steps`` random steps of ``env`` leave its base env's generator and
    torch's global one untouched (a probe: an env that draws only in rare states would pass)."""
    base = env
    while isinstance(base, TransformedEnv):
        base = base.base_env
    if not isinstance(base, LabelledEnv):
        return False
    actions = torch.Generator().manual_seed(0)
    before, global_before = base._rng.get_state(), torch.get_rng_state()
    td = env.reset()
    spec = env.action_spec
    for _ in range(steps):
        action = torch.randint(0, spec.space.n, spec.shape, generator=actions, dtype=spec.dtype)
        td = env.step_and_maybe_reset(td.set("action", action))[1]
    return torch.equal(before, base._rng.get_state()) and torch.equal(global_before, torch.get_rng_state())


def train_seeds(env_fn: Callable[[int, int], EnvBase], cfg: QLearningConfig, seeds: Sequence[int],
                agents: Sequence[TableAgent], *, loggers: Sequence | None = None,
                eval_reward_key: str | None = None, description: str | None = None) -> list[TrainResult]:
    """Train ``agents[k]`` (built for ``cfg`` with ``seed=seeds[k]``, and already started from a
    teacher if wanted) as :func:`~torchrl_automaton.trainers.train` would, all in one loop.

    Args:
        env_fn: ``env_fn(batch_size, seed) -> EnvBase``, the agents' env (the same for every
            seed: one DFA, no per-seed transform), drawing no random numbers.
        cfg: the shared configuration; its ``seed`` is ignored (each seed's is ``seeds[k]``).
        seeds: K distinct seeds.
        agents: one :class:`TableAgent` per seed, which :func:`seed_batch_refusal` accepts;
            their tables are trained in place.
        loggers: one torchrl logger (or ``None``) per seed.
        eval_reward_key, description: as for :func:`~torchrl_automaton.trainers.train`.

    Returns:
        one :class:`TrainResult` per seed, in order, whose metrics equal that seed's single run.
        Its ``replay_buffer`` is ``None`` (a batch keeps no experience), and there is no
        checkpoint: an interrupted batch starts again.

    Example:
        >>> from torchrl_automaton.envs import make_env
        >>> from torchrl_automaton.trainers import QLearningConfig, build_agent, make_agent_env, train_seeds
        >>> cfg = QLearningConfig(target_update="none", replay=False, batch_size=16, lr=0.5,
        ...                       total_frames=64, frames_per_batch=16, num_envs=4, eval_episodes=2)
        >>> dfa = make_env("dungeon_quest").task_dfa()
        >>> env_fn = lambda n, seed: make_agent_env(
        ...     make_env("dungeon_quest", role="teacher", batch_size=[n], seed=seed), cfg, dfa)
        >>> agents = [build_agent(env_fn(4, seed), cfg) for seed in (0, 1)]
        >>> [r.frames for r in train_seeds(env_fn, cfg, [0, 1], agents)]
        [64, 64]
    """
    if not isinstance(cfg, QLearningConfig):
        raise TypeError(f"cfg must be a QLearningConfig (seed batches are tabular), got {type(cfg).__name__}")
    cfg.validate()
    seeds = list(seeds)
    if not seeds or not all(isinstance(s, int) and not isinstance(s, bool) for s in seeds) \
            or len(set(seeds)) != len(seeds):
        raise ValueError(f"seeds must be distinct ints, got {seeds!r}")
    if len(agents) != len(seeds):
        raise ValueError(f"one agent per seed: got {len(agents)} agents for {len(seeds)} seeds")
    loggers = [None] * len(seeds) if loggers is None else list(loggers)
    if len(loggers) != len(seeds):
        raise ValueError(f"one logger (or None) per seed: got {len(loggers)} for {len(seeds)} seeds")
    for seed, agent in zip(seeds, agents):
        refusal = seed_batch_refusal(cfg, agent)
        if refusal is not None:
            raise ValueError(f"the agent of seed {seed} cannot train in a seed batch: {refusal}")
    shapes = {tuple(agent.table.table.shape) for agent in agents}
    in_keys = {agent.in_keys for agent in agents}
    if len(shapes) != 1 or len(in_keys) != 1:
        raise ValueError(f"the agents must have one table shape and one set of inputs, got {sorted(shapes)} over "
                         f"{sorted(in_keys)}")
    K = len(seeds)
    loss_cls, loss_kwargs, estimators, blocks = None, None, [], {}
    if type(agents[0].loss) is DistillationDQNLoss:
        # The paper's distillation: K automaton-level tables stacked [K·Ω, Σ], read at k·Ω + ω.
        loss_cls, (loss_kwargs, estimators) = DistillationDQNLoss, _stacked_teachers(agents)
        blocks = {"automaton_states": estimators[0].num_states,
                  "automaton_state_key": estimators[0].automaton_state_key,
                  "seed_automaton_state_key": loss_kwargs["automaton_state_key"]}
    env = TransformedEnv(env_fn(K * cfg.num_envs, seeds[0]), SeedBlock(K, SEED_KEY, **blocks))
    eval_env = TransformedEnv(env_fn(K * cfg.eval_episodes, seeds[0] + 1), SeedBlock(K, SEED_KEY, **blocks))
    if not (_draws_nothing(env) and _draws_nothing(eval_env)):
        raise ValueError("a seed batch needs an env that draws no random numbers (e.g. a grid from its fixed "
                         "start, not random_start=True): its K seeds would share one stream")
    automaton, crm_rewards, copies = automaton_parts(env, cfg)

    keys = (SEED_KEY, *agents[0].in_keys)
    batch = algorithm(cfg.algo).build(env, cfg, keys, check_keys(env, keys, cfg.baseline), env.action_spec_unbatched,
                                      loss_cls, loss_kwargs)
    theirs = [_hyperparameters(agent) for agent in agents]
    if any(h != _hyperparameters(batch) for h in theirs):
        raise ValueError(f"the agents were built with other hyperparameters than cfg's: {_hyperparameters(batch)} "
                         f"(cfg) against {sorted(set(theirs))}")
    with torch.no_grad():
        for k, agent in enumerate(agents):
            batch.table.table[k].copy_(agent.table.table)
        if estimators:
            batch.loss.value_estimator.eta.copy_(torch.cat([e.eta for e in estimators]))
    generators = [torch.Generator().manual_seed(seed) for seed in seeds]
    batch.exploration_policy = TableExplorationPolicy(batch.policy[0], batch.exploration, generators)
    results = [TrainResult(agent=agent) for agent in agents]
    _learn(env, eval_env, cfg, batch, results, automaton, crm_rewards, copies, buffer=None, loggers=loggers,
           eval_reward_key=eval_reward_key, description=description, last_eval=None, save=None, checkpoint_every=0)
    with torch.no_grad():
        for k, agent in enumerate(agents):
            agent.table.table.copy_(batch.table.table[k])
            agent.exploration.eps.copy_(batch.exploration.eps)
        for k, estimator in enumerate(estimators):
            estimator.eta.copy_(batch.loss.value_estimator.eta.chunk(K)[k])
    return results


def _hyperparameters(agent: TableAgent) -> tuple:
    """What a seed's run reads from its agent beyond the table: step α, γ and the ε schedule."""
    exploration, estimator = agent.exploration, agent.loss.value_estimator
    gamma = getattr(estimator, "base", estimator).gamma  # a DistillationEstimator blends its base's target
    return (agent.alpha, float(gamma), float(exploration.eps),
            float(exploration.eps_init), float(exploration.eps_end), int(exploration.annealing_num_steps))


def _stacked_teachers(agents: Sequence[TableAgent]):
    """``DistillationDQNLoss``'s arguments for the K agents' teachers stacked, and their estimators."""
    estimators = [agent.loss.value_estimator for agent in agents]
    first = estimators[0]
    same = [(float(e.rho), e.min_teacher_count, e.automaton_state_key, e.label_key, tuple(e.q_avg.shape))
            for e in estimators]
    if len(set(same)) != 1:
        raise ValueError(f"the seeds' distillation losses must share ρ, min_teacher_count, keys and table shape, "
                         f"got {sorted(set(same))}")
    stacked = AutomatonQ(torch.cat([e.q_avg for e in estimators]), torch.cat([e.teacher_counts for e in estimators]))
    return {"automaton_q": stacked, "rho": float(first.rho), "automaton_state_key": "seed_automaton_state",
            "label_key": first.label_key, "min_teacher_count": first.min_teacher_count}, estimators
