"""The method's stages, one library call each: config in, a typed artifact out
(:mod:`torchrl_automaton.pipeline.artifacts`). :func:`torchrl_automaton.pipeline.run` chains
them in a run directory; a user may call any one alone.

Example:
    >>> from hydra import compose, initialize_config_dir
    >>> from pathlib import Path
    >>> import torchrl_automaton
    >>> from torchrl_automaton.pipeline import stages
    >>> conf = Path(torchrl_automaton.__file__).resolve().parents[1] / "conf"
    >>> with initialize_config_dir(config_dir=str(conf), version_base="1.3"):
    ...     cfg = compose("train", overrides=["env=dungeon_quest", "algo=qlearning", "dataset.episodes=1500",
    ...                                       "progress=false"])
    >>> dataset = stages.collect(cfg)
    >>> dfa = stages.learn_automaton(cfg, dataset)
    >>> teacher = stages.teacher(cfg, stages.surrogate(cfg, dataset), dfa)
    >>> round(teacher.success["optimal"] - teacher.success["exact"], 9)  # planned: at the surrogate's optimum
    0.0
"""

from __future__ import annotations

import dataclasses
import os
import time
import warnings
from collections.abc import Iterator, Sequence
from typing import Any

import torch
from omegaconf import OmegaConf
from torchrl.envs import TransformedEnv

from torchrl_automaton.automata import DFA, edsm, rpni, sat_dfa
from torchrl_automaton.data import BehaviourConfig, OfflineDataset, collect_dataset, env_signature
from torchrl_automaton.envs import make_env
from torchrl_automaton.objectives import AutomatonQ, planned_experience, teacher_state_values, value_iteration
from torchrl_automaton.pipeline.artifacts import Student, Surrogate
from torchrl_automaton.pipeline.config import Config, env_name, sample_rho, starts_from_teacher
from torchrl_automaton.pipeline.surrogate_data import build_surrogate, source_role
from torchrl_automaton.surrogate import start_success
from torchrl_automaton.trainers import (
    CheckpointLog,
    TeacherFile,
    TeacherStart,
    algorithm,
    build_agent,
    evaluate,
    find_automaton_transform,
    find_product_reward,
    make_agent_env,
    offline_transitions,
    seed_batch_refusal,
    train,
    train_seeds,
)
from torchrl_automaton.trainers.config import MAX_SEED
from torchrl_automaton.transforms import EnvTermination, PotentialAdvice

__all__ = ["StudentRequest", "collect", "learn_automaton", "plan_table", "student", "students", "surrogate",
           "teacher", "warn_teacher_gap"]

# The planned teacher's experience runs this many surrogate episodes side by side: 20k frames in
# 79 batched steps (16 rows took 3 s of TorchRL step overhead), ~2 episodes per row at the
# surrogates' time limits.
PLANNED_EXPERIENCE_ROWS = 256


def env_kwargs(cfg: Config) -> dict[str, Any]:
    """``make_env``'s options for the student env that the config sets."""
    return {} if cfg.env.time_limit is None else {"time_limit": cfg.env.time_limit}


def product_reward(cfg: Config) -> dict[str, Any]:
    """The product reward's coefficients (``cfg.reward``), the same for the teacher in the
    surrogate and the student: ``make_agent_env``'s ``ProductReward`` options."""
    reward = cfg.reward
    return {"accept_reward": reward.accept, "dead_reward": reward.dead, "step_cost": reward.step_cost,
            "shaping": reward.shaping, "shaping_scale": reward.shaping_scale}


def _behaviour(cfg: Config) -> BehaviourConfig:
    return BehaviourConfig(cfg.dataset.explorer_fraction, cfg.dataset.epsilon)


def collect(cfg: Config, path: str | os.PathLike | None = None) -> OfflineDataset | None:
    """Stage 1: ``dataset.episodes`` labelled episodes of the student env (saved to ``path``), and
    as many again (the next seeds) while fewer than ``dataset.min_successes`` of them succeeded,
    up to ``dataset.max_episodes``; ``None`` for ``dataset.episodes=0`` (``loop=rounds
    distill=false``: no offline data)."""
    if cfg.dataset.episodes == 0:
        return None
    parts, successes = [], 0
    # RPNI learns no accepting state from data without a success: with dataset.min_successes the
    # data grows by dataset.episodes at a time (the next seeds) until it holds that many.
    while not parts or (successes < cfg.dataset.min_successes
                        and sum(p.num_episodes for p in parts) + cfg.dataset.episodes <= cfg.dataset.max_episodes):
        seed = (cfg.seed + 100_003 * len(parts)) % (MAX_SEED + 1)
        parts.append(collect_dataset(env_name(cfg), "student", cfg.dataset.episodes,
                                     batch_size=cfg.dataset.batch_size, behaviour=_behaviour(cfg), seed=seed,
                                     **env_kwargs(cfg)))
        successes += parts[-1].summary().successes
    dataset = parts[0] if len(parts) == 1 else OfflineDataset.joined(parts)
    if path is not None:
        dataset.save(path)
    return dataset


#: the functions of ``automaton.learner``'s choices (config.LEARNERS)
LEARNERS = {"rpni": rpni, "edsm": edsm, "sat": sat_dfa}


def learn_automaton(cfg: Config, dataset: OfflineDataset | None) -> DFA:
    """Stage 2: the task DFA from the dataset's labelled traces, by ``automaton.learner`` (the
    smallest consistent DFA by SAT, RPNI, or evidence-driven state merging). No dataset
    (``dataset.episodes=0``, where ``loop=rounds`` starts from nothing): the one-state DFA that
    accepts and rejects nothing, over the env's alphabet."""
    learner = LEARNERS[cfg.automaton.learner]
    if dataset is None:
        alphabet = tuple(env_signature(make_env(env_name(cfg), **env_kwargs(cfg)))["alphabet"])
        return learner([], alphabet_size=len(alphabet), alphabet=alphabet)
    return learner(dataset.traces(collapse_repeats=cfg.collapse_repeats), alphabet_size=len(dataset.alphabet),
                   alphabet=dataset.alphabet)


def surrogate(cfg: Config, dataset: OfflineDataset | None) -> Surrogate:
    """Stage 3: the surrogate teacher MDP from transition counts: of the student's ``dataset``
    through φ_s (``env.surrogate_source=student_abstracted``), or of ``surrogate.episodes`` new
    episodes in the env's teacher map (``teacher_env``; ``dataset`` unused)."""
    source, name = cfg.env.surrogate_source, env_name(cfg)
    data = dataset if source_role(source) == "student" else collect_dataset(
        name, "teacher", cfg.surrogate.episodes, batch_size=cfg.dataset.batch_size, behaviour=_behaviour(cfg),
        seed=cfg.seed)
    env = build_surrogate(name, source, dataset=data, seed=cfg.seed, alpha=cfg.surrogate.alpha,
                          support=cfg.surrogate.support, factor=cfg.env.factor, grid_shape=cfg.env.grid_shape)
    return Surrogate(env.model, env.time_limit, source)


def teacher(cfg: Config, surrogate: Surrogate, dfa: DFA, logger=None) -> TeacherFile:
    """Stage 4: a tabular teacher in surrogate ⊗ DFA, planned by value iteration
    (``teacher_method=planning``) or learned by Q-learning (``qlearning``, the paper's), with the
    ``AutomatonQ`` of its experience and its exact success in the surrogate (see
    :func:`warn_teacher_gap`)."""
    model = surrogate.model
    teacher_cfg = dataclasses.replace(OmegaConf.to_object(cfg.teacher), baseline="no_distill", seed=cfg.seed,
                                      progress=cfg.progress)

    def teacher_env(batch_size: int, seed: int):
        return make_agent_env(surrogate.env(batch_size, seed), teacher_cfg, dfa, **product_reward(cfg))

    if cfg.teacher_method == "planning":
        # The surrogate is a known MDP: solve it, then roll the solution out ε-greedily for the
        # experience AutomatonQ averages over.
        env = teacher_env(teacher_cfg.num_envs, teacher_cfg.seed)
        agent = build_agent(env, teacher_cfg)
        with torch.no_grad():
            agent.policy[0].module.table.copy_(_plan(env, model, teacher_cfg.gamma))
        experience = planned_experience(teacher_env(PLANNED_EXPERIENCE_ROWS, teacher_cfg.seed),
                                        agent.policy[0].module.table.detach(), teacher_cfg.total_frames,
                                        teacher_cfg.eps_end, teacher_cfg.seed)
        metrics = [{"frames": 0, "grad_steps": 0, **evaluate(
            teacher_env(teacher_cfg.eval_episodes, teacher_cfg.seed + 1), agent.policy, reward_key="reward")}]
    else:
        trained = train(teacher_env, teacher_cfg, eval_reward_key="reward", logger=logger, description="teacher")
        agent, experience, metrics = trained.agent, trained.replay_buffer[:], trained.metrics
    table = agent.policy[0].module.table.detach().clone()
    # Exact, not from a few greedy episodes: the surrogate is a known MDP.
    success = {"exact": start_success(model, dfa, surrogate.time_limit, table.argmax(-1)),
               "optimal": start_success(model, dfa, surrogate.time_limit)}
    return TeacherFile(
        table=table, dfa=dfa, metrics=metrics, success=success, loss=agent.loss.state_dict(),
        automaton_q=AutomatonQ.from_experience(experience, agent.policy[0], dfa.num_states, dfa.alphabet_size,
                                               alphabet=dfa.alphabet),
        config={"method": cfg.teacher_method, **dataclasses.asdict(teacher_cfg)})


def plan_table(cfg: Config, surrogate: Surrogate, dfa: DFA) -> torch.Tensor:
    """The planned teacher's table alone: value iteration in surrogate ⊗ ``dfa`` under the run's
    product reward (what :func:`teacher` computes with ``teacher_method=planning``, without the
    experience it rolls out)."""
    teacher_cfg = dataclasses.replace(OmegaConf.to_object(cfg.teacher), baseline="no_distill", seed=cfg.seed)
    env = make_agent_env(surrogate.env(1, cfg.seed), teacher_cfg, dfa, **product_reward(cfg))
    return _plan(env, surrogate.model, teacher_cfg.gamma)


def _plan(env, model, gamma: float) -> torch.Tensor:
    return value_iteration(model, find_automaton_transform(env), find_product_reward(env), gamma)


def warn_teacher_gap(cfg: Config, success: dict[str, float]) -> None:
    """Warn when the teacher's exact success is more than ``teacher_gap_warning`` below the
    surrogate's optimum: the transfer can only pass on what the teacher knows."""
    gap = success["optimal"] - success["exact"]
    if gap > cfg.teacher_gap_warning:
        warnings.warn(f"the teacher's greedy success in the surrogate, {success['exact']:.1%}, is {gap:.1%} below "
                      f"the surrogate's optimum {success['optimal']:.1%} (more than teacher_gap_warning="
                      f"{cfg.teacher_gap_warning}): distillation can only pass on what the teacher knows", stacklevel=3)


@dataclasses.dataclass
class StudentRequest:
    """What stage 5 of one run reads: :func:`student`'s arguments (for :func:`students`)."""

    cfg: Config
    dfa: DFA | None
    teacher: TeacherFile | None = None
    surrogate: Surrogate | None = None
    dataset: OfflineDataset | None = None
    logger: Any = None
    checkpoint_path: str | os.PathLike | None = None
    resume: bool = False
    checkpoint_identity: dict[str, str] | None = None
    checkpoint_log: CheckpointLog | None = None


@dataclasses.dataclass
class _StudentSetup:
    cfg: Any  # the student's TrainConfig
    env_fn: Any  # env_fn(batch_size, seed, start_anywhere)
    env: Any  # the training env the agent was built on
    agent: Any
    figures: dict[str, dict[str, float]]


def student(cfg: Config, dfa: DFA | None, *, teacher: TeacherFile | None = None,
            surrogate: Surrogate | None = None, dataset: OfflineDataset | None = None, logger=None,
            checkpoint_path: str | os.PathLike | None = None, resume: bool = False,
            checkpoint_identity: dict[str, str] | None = None, checkpoint_log: CheckpointLog | None = None) -> Student:
    """Stage 5: the student in the real env (⊗ ``dfa`` for the automaton baselines), with the
    teacher's knowledge when ``distill=true`` by the ``transfer`` mode: ``paper`` (the
    DistillationEstimator's ``Q_avg`` blend + init), ``lifted`` (the teacher's table through φ_s
    as the start) or ``advice`` (Φ = V_T(φ_s(s), ω) in the reward). A network student's prior is
    fitted on the ``dataset``'s positions. ``checkpoint_path``/``resume``: a resumable run, its
    checkpoint marked with ``checkpoint_identity`` and reported to ``checkpoint_log``
    (:func:`~torchrl_automaton.trainers.train`'s)."""
    if cfg.loop.mode == "rounds":
        # rounds builds on this module's stages (it re-runs them), so it is imported here
        from torchrl_automaton.pipeline.rounds import train_in_rounds

        if resume:
            print("[rounds] loop.mode=rounds keeps no mid-run checkpoint: the student stage starts over")
        return train_in_rounds(cfg, dfa, teacher=teacher, surrogate=surrogate, dataset=dataset, logger=logger)
    setup = _student_setup(cfg, dfa, teacher, surrogate, dataset)
    student_cfg = setup.cfg
    eval_env = setup.env_fn(student_cfg.eval_episodes, student_cfg.seed + 1, False)
    offline = None
    if student_cfg.offline_ratio:
        if dataset is None:
            raise ValueError(f"an offline share of {student_cfg.offline_ratio} replays the offline dataset: pass it")
        offline = offline_transitions(dataset, setup.env, student_cfg.offline_episodes)
    trained = train(setup.env, student_cfg, eval_env=eval_env, random_start_env=random_start_eval_env(cfg, setup),
                    offline_data=offline, agent=setup.agent, logger=logger,
                    description="student", checkpoint_path=checkpoint_path,
                    checkpoint_every=cfg.checkpoint_every if checkpoint_path is not None else 0, resume=resume,
                    checkpoint_identity=checkpoint_identity, checkpoint_log=checkpoint_log,
                    keep_experience=False)  # no later stage reads a student's experience
    return Student(loss=trained.agent.loss.state_dict(), config=dataclasses.asdict(student_cfg),
                   metrics=trained.metrics, figures=setup.figures)


def random_start_eval_env(cfg: Config, setup: _StudentSetup):
    """The ``env.eval_random_starts`` rows that evaluate a student from random starts (seed + 2:
    apart from its training rows, seed, and its map-start evaluation, seed + 1), or ``None``."""
    if not cfg.env.eval_random_starts:
        return None
    return setup.env_fn(cfg.env.eval_random_starts, setup.cfg.seed + 2, True)


def students(requests: Sequence[StudentRequest]) -> Iterator[tuple[int, tuple[Student, float, int | None]]]:
    """Stage 5 of several seeds of one configuration (``run_seeds``): the seeds that learned the
    same DFA train as one :func:`~torchrl_automaton.trainers.train_seeds` batch where they can,
    the others (and a seed that resumes from its own checkpoint) with :func:`student`, one after
    the other. Either way each seed's ``Student`` is its single run's. Says on stdout which seeds
    trained how, and why not as a batch.

    Yields ``(i, (student, seconds, batch))`` for ``requests[i]`` as soon as its group has
    trained: its ``Student``, its seconds (a batch's shared equally by its seeds) and the size of
    the batch it trained in (``None``: alone).
    """
    requests = list(requests)
    groups: list[list[int]] = []  # the seeds of each learned DFA, in order; a resuming seed alone
    alone = [_resumes(request) for request in requests]
    for i, request in enumerate(requests):
        group = None if alone[i] else next(
            (g for g in groups if not alone[g[0]] and requests[g[0]].dfa == request.dfa), None)
        if group is None:
            groups.append([i])
        else:
            group.append(i)
    for group in groups:
        batch = [requests[i] for i in group]
        start = time.perf_counter()
        trained, why = _seed_batch(batch)
        if why is None:
            share = (time.perf_counter() - start) / len(group)
            if len(requests) > 1:
                print(f"[students] seeds {[r.cfg.seed for r in batch]}: one seed batch")
            yield from ((i, (one, share, len(group))) for i, one in zip(group, trained))
            continue
        if len(requests) > 1:
            print(f"[students] seeds {[r.cfg.seed for r in batch]}: one after the other ({why})")
        for i, r in zip(group, batch):
            start = time.perf_counter()
            one = student(r.cfg, r.dfa, teacher=r.teacher, surrogate=r.surrogate, dataset=r.dataset, logger=r.logger,
                          checkpoint_path=r.checkpoint_path, resume=r.resume,
                          checkpoint_identity=r.checkpoint_identity, checkpoint_log=r.checkpoint_log)
            yield i, (one, time.perf_counter() - start, None)


def _resumes(request: StudentRequest) -> bool:
    return bool(request.resume and request.checkpoint_path is not None and os.path.exists(request.checkpoint_path))


def _seed_batch(requests: list[StudentRequest]) -> tuple[list[Student], str | None]:
    """The students of ``requests`` (one DFA) trained as one seed batch, or ``([], why not)``."""
    why = _batch_refusal(requests)
    if why is not None:
        return [], why
    setups = [_student_setup(r.cfg, r.dfa, r.teacher, r.surrogate, r.dataset) for r in requests]
    why = next((f"seed {r.cfg.seed}: {reason}" for r, s in zip(requests, setups)
                for reason in [seed_batch_refusal(s.cfg, s.agent)] if reason is not None), None)
    first = setups[0]
    if why is None:  # the seeds' envs are one env (one DFA, one config): probing one probes them all
        why = seed_batch_refusal(first.cfg, first.agent, first.env)
    if why is not None:
        return [], why
    for r in requests:  # a batch keeps no checkpoint: one left by an earlier run would be resumed later
        if r.checkpoint_path is not None and os.path.exists(r.checkpoint_path):
            os.unlink(r.checkpoint_path)
    trained = train_seeds(lambda n, seed: first.env_fn(n, seed, False), first.cfg, [s.cfg.seed for s in setups],
                          [s.agent for s in setups], loggers=[r.logger for r in requests], description="students")
    return [Student(loss=s.agent.loss.state_dict(), config=dataclasses.asdict(s.cfg), metrics=t.metrics,
                    figures=s.figures) for s, t in zip(setups, trained)], None


def _batch_refusal(requests: Sequence[StudentRequest]) -> str | None:
    """Why these runs' students cannot share one seed batch (checked before any is built)."""
    if len(requests) < 2:
        return "a single seed"
    cfg = requests[0].cfg
    if not algorithm(cfg.algo.algo).tabular:
        return f"algo={cfg.algo.algo} is not tabular"
    if cfg.env.random_start:
        return "env.random_start=true: the training rows draw their starts"
    if cfg.distill and cfg.transfer == "advice":
        return "transfer=advice puts each seed's own teacher into its env's reward"
    if cfg.loop.mode == "rounds":
        return "loop.mode=rounds: each seed re-learns its own DFA and surrogate"
    if cfg.env.eval_random_starts:
        return "env.eval_random_starts>0: each seed's random-start evaluation draws from its own env"
    return None


def _student_setup(cfg: Config, dfa: DFA | None, teacher: TeacherFile | None, surrogate: Surrogate | None,
                   dataset: OfflineDataset | None) -> _StudentSetup:
    """The student's config, env factory and agent, started from the teacher if the run transfers."""
    automaton_method = cfg.baseline in ("automaton", "crm")
    paper = cfg.distill and cfg.transfer == "paper"
    if cfg.distill and (teacher is None or surrogate is None):
        raise ValueError("distill=true needs the teacher and its surrogate")
    spec = algorithm(cfg.algo.algo)
    prior = starts_from_teacher(cfg)
    if prior and not spec.tabular and dataset is None:
        raise ValueError(f"a {spec.name} student's start from the teacher is fitted on the dataset's states: pass "
                         "the collected dataset")
    trainer_baseline = {"automaton": "distill" if paper else "no_distill"}.get(cfg.baseline, cfg.baseline)
    # A student that starts from the teacher's values may explore less (transfer_epsilon), need
    # not begin with uniform-random actions (transfer_random_frames), take smaller steps
    # (transfer_lr, transfer_adam_eps) and replay the offline data (transfer_offline_ratio).
    fine_tuning = {field: value for field, value in (
        ("eps_init", cfg.transfer_epsilon), ("init_random_frames", cfg.transfer_random_frames),
        ("lr", cfg.transfer_lr), ("adam_eps", cfg.transfer_adam_eps), ("offline_ratio", cfg.transfer_offline_ratio),
    ) if prior and value is not None}
    student_cfg = dataclasses.replace(OmegaConf.to_object(cfg.algo), baseline=trainer_baseline, seed=cfg.seed,
                                      progress=cfg.progress, **fine_tuning)
    figures: dict[str, dict[str, float]] = {}
    advice = None
    if cfg.distill and cfg.transfer == "advice":
        advice = PotentialAdvice(teacher_state_values(teacher.table), student_cfg.gamma,
                                 surrogate.model.state_abstraction())
        figures["advice"] = {"potential_min": round(float(advice.potential.min()), 6),
                             "potential_max": round(float(advice.potential.max()), 6)}

    name = env_name(cfg)

    def student_env(batch_size: int, seed: int, start_anywhere: bool):
        base = make_env(name, batch_size=[batch_size], seed=seed, **env_kwargs(cfg),
                        **({"random_start": True} if start_anywhere else {}))
        if cfg.loop.mode == "rounds":  # the episodes' evidence: did the env end them, or the DFA?
            base = TransformedEnv(base, EnvTermination())
        if not automaton_method:
            return make_agent_env(base, student_cfg)
        if cfg.student_reward == "env":  # the paper's student: the env's own reward, ω in the state
            return make_agent_env(base, student_cfg, dfa, product_reward=False)
        return make_agent_env(base, student_cfg, dfa, advice=None if advice is None else advice.clone(),
                              **product_reward(cfg))

    loss_cls, loss_kwargs = None, None
    if paper:
        loss_cls = spec.distillation_loss
        loss_kwargs = {"automaton_q": teacher.automaton_q,
                       "rho": sample_rho(cfg.distill_rho, cfg.distill_rho_per, student_cfg)}
    torch.manual_seed(student_cfg.seed)
    # Only the training rows start anywhere; evaluation (seed + 1) starts at the map's start.
    env = student_env(student_cfg.num_envs, student_cfg.seed, cfg.env.random_start)
    agent = build_agent(env, student_cfg, loss_cls=loss_cls, loss_kwargs=loss_kwargs)
    if prior:
        figures.update(spec.start_from_teacher(cfg.transfer, agent, _teacher_start(cfg, spec, teacher, surrogate,
                                                                                   dataset), env))
    return _StudentSetup(student_cfg, student_env, env, agent, figures)


def _teacher_start(cfg: Config, spec, teacher: TeacherFile, surrogate: Surrogate,
                   dataset: OfflineDataset | None) -> TeacherStart:
    """What the student's start reads: the teacher's tables and the surrogate's φ_s, φ_a and, for
    a network student, the dataset's positions as the env observes them."""
    model = surrogate.model
    phi_s = model.state_abstraction()
    observation = cells = None
    if not spec.tabular:
        positions = dataset.steps["position"]
        # seeded: observe() is deterministic, and an unseeded env would draw from torch's RNG
        observation = make_env(env_name(cfg), seed=cfg.seed, **env_kwargs(cfg)).dynamics.observe(positions)
        cells = phi_s(positions)
    return TeacherStart(table=teacher.table, automaton_q=teacher.automaton_q, state_abstraction=phi_s,
                        action_abstraction=model.action_abstraction(), observation=observation, cells=cells,
                        seed=cfg.seed, actor_start=cfg.algo.get("actor_start", "ascent"),
                        prior_steps=cfg.algo.get("prior_steps", TeacherStart.prior_steps))
