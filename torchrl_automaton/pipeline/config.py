"""The pipeline's configuration: the schema ``experiments/train.py`` composes with Hydra
(``conf/``), its validation before any stage runs, and what makes two runs the same run.

The dataclasses are the structured schema (``ConfigStore`` name ``train_schema``; importing this
module registers it and the ``fraction``, ``transfer_tag`` and ``per_transfer`` resolvers
``conf/`` uses). Their defaults are the methods of runs made before a field existed, so that
``skip_done`` matches a stored config without the field only at that default; ``conf/train.yaml``
and ``conf/env/`` set today's.

Example:
    >>> from hydra import compose, initialize_config_dir
    >>> from pathlib import Path
    >>> import torchrl_automaton
    >>> from torchrl_automaton.pipeline.config import check
    >>> conf = Path(torchrl_automaton.__file__).resolve().parents[1] / "conf"
    >>> with initialize_config_dir(config_dir=str(conf), version_base="1.3"):
    ...     cfg = compose("train", overrides=["env=dungeon_quest", "algo=qlearning"])
    >>> check(cfg)  # the whole config, before any stage
    >>> cfg.teacher_method, cfg.reward.shaping_scale
    ('planning', 0.9)
"""

from __future__ import annotations

import dataclasses
import inspect
import math
import re
import warnings
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

from hydra.core.config_store import ConfigStore
from omegaconf import MISSING, OmegaConf

from torchrl_automaton.envs import (
    ContinuousEnv,
    LabelledGymEnv,
    load_factory,
    make_env,
    register_env,
    registered_envs,
)
from torchrl_automaton.envs.registry import env_factory, env_roles
from torchrl_automaton.labelled_env import ground_truth_dfa
from torchrl_automaton.pipeline.planner import ARTIFACTS, MADE_BY, STAGES, method_stages
from torchrl_automaton.pipeline.surrogate_data import SOURCES as SURROGATE_SOURCES
from torchrl_automaton.pipeline.surrogate_data import default_abstractions, source_role
from torchrl_automaton.surrogate import GridCoarsening
from torchrl_automaton.trainers import QLearningConfig, TrainConfig, algorithm, registered_algorithms
from torchrl_automaton.trainers.config import MAX_SEED

__all__ = ["BASELINES", "DFA_SOURCES", "LEARNERS", "LOGGERS", "STAGES", "STUDENT_REWARDS", "TEACHER_METHODS",
           "TRANSFERS", "AutomatonConfig", "Config", "DatasetConfig", "EnvConfig", "RewardConfig", "SurrogateConfig",
           "check", "env_name", "offline_ratio", "override_keys", "register_factory", "run_identity", "same_run",
           "sample_rho",
           "starts_from_teacher", "unknown_keys"]

BASELINES = ("automaton", "crm", "no_automaton", "qas")
# Collection rows past which a gym env (copies in a SerialEnv) only costs construction time.
GYM_COLLECTION_ROWS = 64
TEACHER_METHODS = ("planning", "qlearning")
# paper: §4.3's Q_avg blend + init; lifted: the teacher's table through φ_s as the start;
# advice: potential-based advice Φ = V_T(φ_s(s), ω) in the reward (docs/distillation.md)
TRANSFERS = ("paper", "lifted", "advice")
STUDENT_REWARDS = ("product", "env")
DFA_SOURCES = ("learned", "ground_truth")
# the automaton learner of the rpni stage (automata.rpni, automata.edsm: state merging; automata.sat: the
# smallest consistent DFA)
LEARNERS = ("rpni", "edsm", "sat")
# the product reward's keys in the env node of configs stored before the reward node existed
REWARD_KEYS_BEFORE = ("step_cost", "shaping", "shaping_scale")
LOGGERS = ("csv", "tensorboard", "none")
LOOPS = ("once", "rounds")

# `eps_frames: ${fraction:${.total_frames},0.5}` in the algo configs.
OmegaConf.register_new_resolver("fraction", lambda total, share: int(total * share), replace=True)
# The run directory names the transfer mode only where there is a teacher.
OmegaConf.register_new_resolver("transfer_tag", lambda distill, transfer: f"-{transfer}" if distill else "",
                                replace=True)
# The run directory of seed N is seedN; that of seeds=[0,1,2] is seeds0_1_2/, which holds seed0/ ... seed2/.
OmegaConf.register_new_resolver(
    "seed_tag", lambda seed, seeds: f"seed{seed}" if seeds is None else "seeds" + "_".join(str(s) for s in seeds),
    replace=True)
# `factor: ${per_transfer:${transfer},2,1}` in conf/env/: one value for the paper's transfer and
# one for the state-level ones (lifted, advice), which read φ_s and so need a surrogate over the
# student's own states.
# The run directory of loop.mode=rounds ends in -rounds (a one-shot run's name is unchanged).
OmegaConf.register_new_resolver("loop_tag", lambda mode: "" if mode == "once" else f"-{mode}", replace=True)
OmegaConf.register_new_resolver(
    "per_transfer", lambda transfer, paper, state_level: paper if transfer == "paper" else state_level,
    replace=True)
# `${when:${algo.algo},dqn,5.0e-5}`: the value where the first two agree, else null.
OmegaConf.register_new_resolver("when", lambda chosen, name, value: value if chosen == name else None, replace=True)
# `episodes: ${per_loop:${loop.mode},2000,25}` in conf/train.yaml: one value per loop.
OmegaConf.register_new_resolver("per_loop", lambda mode, once, rounds: rounds if mode == "rounds" else once,
                                replace=True)
# The built-in grid domains, where the tabular method's default loop is rounds.
GRID_DOMAINS = ("dungeon_quest", "officeworld", "blind_craftsman", "building_bridge")


def default_loop(env: str, algo: str, baseline: str, dfa_source: str, distill: bool, transfer: str,
                 teacher_method: str) -> str:
    """conf/train.yaml's ``loop.mode`` where no ``loop=`` is chosen: ``rounds`` for the method the
    loop is built for, on the grid domains, where it spent the fewest total env frames (a tabular
    student of the learned DFA started from the planned teacher's lifted table), else ``once``:
    every baseline and ablation, the deep students (the bare command) and a user's env.

    >>> default_loop("officeworld", "qlearning", "automaton", "learned", True, "lifted", "planning")
    'rounds'
    >>> default_loop("officeworld", "dqn", "automaton", "learned", True, "lifted", "planning")
    'once'
    >>> default_loop("my_env", "qlearning", "automaton", "learned", True, "lifted", "planning")
    'once'
    """
    method = (algo == "qlearning" and baseline == "automaton" and dfa_source == "learned" and distill is True
              and transfer == "lifted" and teacher_method == "planning")
    return "rounds" if env in GRID_DOMAINS and method else "once"


OmegaConf.register_new_resolver("default_loop", default_loop, replace=True)


@dataclass
class EnvConfig:
    name: str = MISSING
    factory: str | None = None             # a user env: "package.module:function", registered as `name`
    time_limit: int | None = None          # the student env's; null: the env's default
    random_start: bool = False             # training rows start anywhere (evaluation: the map's start)
    eval_random_starts: int = 0            # each student evaluation adds this many greedy episodes from random starts
    surrogate_source: str = "teacher_env"  # teacher_env | student_abstracted
    factor: int = 2                        # φ_s of student_abstracted (grid coarsening)
    grid_shape: list[int] = field(default_factory=lambda: [5, 5])  # φ_s of a continuous env
    teacher_frames: int = 20_000
    teacher_lr: float = 0.5                # the tabular teacher's α; smaller in a stochastic surrogate
    frames: dict[str, int] = field(default_factory=dict)  # student frames per algo


@dataclass
class RewardConfig:
    """The product reward's coefficients, given to the teacher in the surrogate and to the
    student alike: the option an env yaml chooses (``conf/reward/``, e.g.
    ``- /reward@_global_.reward: grid``; ``reward=NAME`` or ``reward.KEY=`` on the command line).
    Like the other nodes' defaults, these are what runs made before a field existed had, but
    ``shaping_scale``: every stored reward node holds it, and its default is the grids' 0.9 so
    that a user env's yaml without a reward line gets what the built-in grids get."""

    accept: float = 1.0                    # on entering an accepting DFA state (terminal)
    dead: float = -1.0                     # on entering a dead DFA state (terminal)
    step_cost: float = 0.01                # per non-terminal step
    shaping: bool = True                   # potential shaping from the DFA
    shaping_scale: float = 0.9             # k of k·(γΦ(ω') − Φ(ω)); a user env gets the grids' (continuous: 1.0)


@dataclass
class DatasetConfig:
    episodes: int = 2000
    min_successes: int = 0      # collect dataset.episodes more while fewer episodes succeeded (loop=rounds: 1)
    max_episodes: int = 2000    # ... up to this many in all
    batch_size: int = 1024
    explorer_fraction: float = 0.75
    epsilon: float = 0.3


@dataclass
class AutomatonConfig:
    learner: str = "rpni"  # runs made before the option learned with RPNI


@dataclass
class LoopConfig:
    """How often the student's experience flows back (``pipeline.rounds``): ``once`` (collect,
    learn, plan, transfer, each once) or ``rounds`` (the student trains ``round_frames`` frames
    at a time; its episodes then re-learn the DFA where one contradicts it and extend the
    surrogate's counts, and the teacher is re-planned)."""

    mode: str = "once"                 # runs made before the option were one-shot
    round_frames: int = 2048           # student frames per round
    replan_on_new_pairs: bool = True   # re-plan when the student visits (s, a) pairs the surrogate never counted


@dataclass
class SurrogateConfig:
    episodes: int = 2000
    alpha: float = 0.0
    support: str = "observed"


@dataclass
class Config:
    env: EnvConfig = field(default_factory=EnvConfig)
    reward: RewardConfig = field(default_factory=RewardConfig)
    algo: TrainConfig = field(default_factory=TrainConfig)  # an algorithm's node: conf/algo/<name>.yaml
    teacher: QLearningConfig = field(default_factory=QLearningConfig)
    seed: int = 0
    seeds: list[int] | None = None  # several seeds in one process (run_seeds), one run directory each
    baseline: str = "automaton"
    distill: bool = True
    distill_rho: float = 0.99
    distill_rho_per: str = "sample"
    distill_init: bool = True
    dfa_source: str = "learned"
    # The methods of runs made before these fields existed: skip_done matches a stored config
    # without them only at these defaults (conf/train.yaml sets today's).
    transfer: str = "paper"
    student_reward: str = "product"
    transfer_epsilon: float | None = None
    transfer_random_frames: int | None = None
    transfer_lr: float | None = None
    transfer_offline_ratio: float | None = None
    transfer_adam_eps: float | None = None
    teacher_method: str = "qlearning"
    teacher_gap_warning: float = 0.01
    dataset: DatasetConfig = field(default_factory=DatasetConfig)
    automaton: AutomatonConfig = field(default_factory=AutomatonConfig)
    loop: LoopConfig = field(default_factory=LoopConfig)
    collapse_repeats: bool = False
    surrogate: SurrogateConfig = field(default_factory=SurrogateConfig)
    dataset_path: str | None = None
    dfa_path: str | None = None
    teacher_path: str | None = None
    stop_after: str | None = None
    logger: str = "csv"
    checkpoint_every: int = 50_000
    resume: bool = False
    overwrite: bool = False  # a fresh run may replace another run's artifacts in its directory
    skip_done: bool = False
    progress: bool = True


ConfigStore.instance().store(name="train_schema", node=Config)
for _name in registered_algorithms():  # conf/algo/<name>.yaml's defaults name its node
    ConfigStore.instance().store(group="algo", name=f"{_name}_schema", node=algorithm(_name).config)


def check(cfg: Config, env_group: str | None = None, overrides: Sequence[str] = ()) -> None:
    """Validate the whole composed config before any stage runs; refuse combinations that would
    silently run something else than asked. ``env_group`` is the ``env=`` choice and
    ``overrides`` the command line's (Hydra's task overrides), where main knows them."""
    unknown = unknown_keys(cfg, Config)
    if unknown:
        raise ValueError(f"unknown config keys {unknown}: not in the schema (a typo, or a '+key' that nothing reads)")
    env_name(cfg)
    for name, value, choices in (("baseline", cfg.baseline, BASELINES), ("dfa_source", cfg.dfa_source, DFA_SOURCES),
                                 ("logger", cfg.logger, LOGGERS), ("env.name", cfg.env.name, registered_envs()),
                                 ("automaton.learner", cfg.automaton.learner, LEARNERS),
                                 ("loop.mode", cfg.loop.mode, LOOPS),
                                 ("teacher_method", cfg.teacher_method, TEACHER_METHODS),
                                 ("transfer", cfg.transfer, TRANSFERS),
                                 ("student_reward", cfg.student_reward, STUDENT_REWARDS),
                                 ("distill_rho_per", cfg.distill_rho_per, ("sample", "visit")),
                                 ("env.surrogate_source", cfg.env.surrogate_source, SURROGATE_SOURCES),
                                 ("surrogate.support", cfg.surrogate.support, ("all", "observed"))):
        if value not in choices:
            raise ValueError(f"{name} must be one of {list(choices)}, got {value!r}")
    if cfg.overwrite and cfg.resume:
        raise ValueError("overwrite=true and resume=true contradict each other: resume continues the run in the run "
                         "directory, overwrite replaces it with a fresh one; give one of them")
    if env_group is not None and env_group != cfg.env.name:
        raise ValueError(f"env.name={cfg.env.name!r} does not match env={env_group!r}: the env group sets the "
                         f"domain's settings; choose the domain with env={cfg.env.name} instead")
    for name, value, low in (("seed", cfg.seed, 0), ("checkpoint_every", cfg.checkpoint_every, 0),
                             ("dataset.episodes", cfg.dataset.episodes, 0),
                             ("dataset.batch_size", cfg.dataset.batch_size, 1),
                             ("loop.round_frames", cfg.loop.round_frames, 1),
                             ("dataset.min_successes", cfg.dataset.min_successes, 0),
                             ("dataset.max_episodes", cfg.dataset.max_episodes, 0),
                             ("surrogate.episodes", cfg.surrogate.episodes, 1), ("env.factor", cfg.env.factor, 1),
                             ("env.teacher_frames", cfg.env.teacher_frames, 1),
                             ("env.eval_random_starts", cfg.env.eval_random_starts, 0),
                             *((f"env.frames.{k}", v, 1) for k, v in cfg.env.frames.items()),
                             *((f"env.grid_shape[{i}]", v, 1) for i, v in enumerate(cfg.env.grid_shape)),
                             *((("env.time_limit", cfg.env.time_limit, 1),) if cfg.env.time_limit is not None else ())):
        if isinstance(value, bool) or not isinstance(value, int) or value < low:
            raise ValueError(f"{name} must be an int >= {low}, got {value!r}")
    if cfg.dataset.min_successes and cfg.dataset.max_episodes < cfg.dataset.episodes:
        raise ValueError(f"dataset.max_episodes={cfg.dataset.max_episodes} is below dataset.episodes="
                         f"{cfg.dataset.episodes}: the first collection alone is larger")
    if cfg.dataset.episodes == 0 and not (cfg.loop.mode == "rounds" and not cfg.distill):
        raise ValueError("dataset.episodes=0: only loop=rounds distill=false (JIRP's loop: the DFA learned from the "
                         "student's own episodes) starts without offline data; every other method learns its DFA or "
                         "its surrogate from the dataset, so it needs at least one episode")
    if cfg.seed > MAX_SEED:
        raise ValueError(f"seed must be at most {MAX_SEED}, got {cfg.seed}")
    if cfg.seeds is not None:
        seeds = list(cfg.seeds)
        if (not seeds or len(set(seeds)) != len(seeds)
                or any(isinstance(s, bool) or not isinstance(s, int) or not 0 <= s <= MAX_SEED for s in seeds)):
            raise ValueError(f"seeds must be null or a non-empty list of distinct ints in [0, {MAX_SEED}], got {seeds}")
        if "seed" in override_keys(overrides):
            raise ValueError("seed= and seeds= are both given: seeds=[...] runs each of its seeds (seed is then "
                             "unused)")
    if len(cfg.env.grid_shape) != 2:
        raise ValueError(f"env.grid_shape must be two cell counts [rows, columns], got {list(cfg.env.grid_shape)}")
    for name, value, low, high in (("distill_rho", cfg.distill_rho, 0.0, 1.0),
                                   ("teacher_gap_warning", cfg.teacher_gap_warning, 0.0, 1.0),
                                   ("reward.accept", cfg.reward.accept, -math.inf, math.inf),
                                   ("reward.dead", cfg.reward.dead, -math.inf, math.inf),
                                   ("reward.step_cost", cfg.reward.step_cost, -math.inf, math.inf),
                                   ("reward.shaping_scale", cfg.reward.shaping_scale, 0.0, math.inf),
                                   ("env.teacher_lr", cfg.env.teacher_lr, 0.0, math.inf),
                                   ("dataset.explorer_fraction", cfg.dataset.explorer_fraction, 0.0, 1.0),
                                   ("dataset.epsilon", cfg.dataset.epsilon, 0.0, 1.0),
                                   ("surrogate.alpha", cfg.surrogate.alpha, 0.0, math.inf)):
        if not (math.isfinite(value) and low <= value <= high):
            raise ValueError(f"{name} must be a finite number in [{low}, {high}], got {value}")
    if cfg.reward.shaping_scale <= 0:
        raise ValueError(f"reward.shaping_scale must be > 0 (the factor of the shaping potential), got "
                         f"{cfg.reward.shaping_scale}")
    if cfg.distill and cfg.teacher.gamma != cfg.algo.gamma:
        raise ValueError(f"teacher.gamma={cfg.teacher.gamma} and algo.gamma={cfg.algo.gamma} differ: the teacher's "
                         "values and the student's product reward (its shaping's γ) must share one scale for the "
                         "transfer (teacher.gamma follows algo.gamma unless set)")
    if cfg.teacher.algo != "qlearning":
        raise ValueError(f"teacher.algo must be 'qlearning' (the teacher is a table over the surrogate's states), "
                         f"got {cfg.teacher.algo!r}")
    # Each node on its own first: the checks below compare its fields (transfer_epsilon with
    # algo.eps_end), and a bad field must be named as itself.
    for name in ("algo", "teacher"):
        try:
            OmegaConf.to_object(cfg[name]).validate()
        except (TypeError, ValueError) as err:
            raise type(err)(_node_message(name, err)) from err
    reference = _reference_env(cfg)
    if isinstance(reference, LabelledGymEnv) and cfg.dataset.batch_size > GYM_COLLECTION_ROWS:
        warnings.warn(f"dataset.batch_size={cfg.dataset.batch_size} collects with as many copies of the gym env "
                      f"{cfg.env.name!r} side by side (1,024 took 39 s to build); a gym env is stepped one copy at "
                      f"a time, so {GYM_COLLECTION_ROWS} collect as fast", stacklevel=2)
    continuous = isinstance(reference, ContinuousEnv)
    teacher_map = "teacher" in env_roles(cfg.env.name)
    if cfg.env.eval_random_starts and not _takes_random_start(cfg.env.name):
        raise ValueError(f"env.eval_random_starts={cfg.env.eval_random_starts} evaluates the student from random "
                         f"starts, but the factory of env {cfg.env.name!r} takes no random_start option: set "
                         "env.eval_random_starts=0, or give the factory random_start (bool: reset anywhere valid)")
    if cfg.distill and source_role(cfg.env.surrogate_source) == "teacher" and not teacher_map:
        raise ValueError(f"env.surrogate_source=teacher_env collects in the env's teacher map, but env "
                         f"{cfg.env.name!r} has none (its factory builds only the student); use "
                         "env.surrogate_source=student_abstracted")
    student = algorithm(cfg.algo.algo, "algo.algo")
    if starts_from_teacher(cfg) and not student.tabular and not hasattr(reference, "dynamics"):
        raise ValueError(f"a {cfg.algo.algo} student's prior from the teacher observes dataset positions through the "
                         f"built-in envs' observation tables; env {cfg.env.name!r} has none (use algo=qlearning, or "
                         "distill_init=false with transfer=paper)")
    if cfg.dfa_source == "ground_truth" and ground_truth_dfa(reference) is None:
        raise ValueError(f"dfa_source=ground_truth needs the env's task_dfa(); env {cfg.env.name!r} has none "
                         "(use dfa_source=learned)")
    for key in override_keys(overrides):
        if key == "env.grid_shape" and not continuous:
            raise ValueError(f"env.grid_shape discretizes a continuous env; {cfg.env.name!r} is a grid (its "
                             "abstraction is env.factor)")
        if key == "env.factor" and continuous:
            raise ValueError(f"env.factor coarsens a grid; {cfg.env.name!r} is continuous (its abstraction is "
                             "env.grid_shape)")
    if cfg.stop_after is not None and cfg.stop_after not in STAGES[:-1]:
        raise ValueError(f"stop_after must be one of {list(STAGES[:-1])} or null, got {cfg.stop_after!r}")
    if cfg.distill and cfg.baseline not in ("automaton", "crm"):
        raise ValueError(f"distill=true transfers into an automaton student; baseline={cfg.baseline!r} needs "
                         "distill=false")
    if cfg.distill and cfg.baseline == "crm" and cfg.transfer == "paper":
        raise ValueError("transfer=paper blends Q_avg into the automaton student's targets; with baseline=crm use "
                         "transfer=lifted or transfer=advice (or distill=false)")
    needed = method_stages(cfg)
    for artifact, key in ARTIFACTS.items():
        if cfg[key] is not None and MADE_BY[artifact] not in needed:
            raise ValueError(f"{key}={cfg[key]!r} is given, but {_unused_because(cfg, artifact)}, so it would be "
                             f"ignored: drop {key}")
    if cfg.distill:
        _check_state_abstraction(cfg, continuous)
    for name, within, expected in (("transfer_lr", lambda v: v > 0, "a finite number > 0"),
                                   ("transfer_adam_eps", lambda v: v > 0, "a finite number > 0"),
                                   ("transfer_offline_ratio", lambda v: 0.0 <= v < 1.0, "a number in [0, 1)")):
        value = cfg[name]
        if value is not None and (isinstance(value, bool) or not isinstance(value, float)
                                  or not math.isfinite(value) or not within(value)):
            raise ValueError(f"{name} must be null or {expected}, got {value!r}")
    if cfg.transfer_adam_eps is not None and "adam_eps" not in {f.name for f in dataclasses.fields(student.config)}:
        raise ValueError(f"transfer_adam_eps sets a DQN student's Adam ε; algo={cfg.algo.algo!r} has no algo.adam_eps")
    if cfg.transfer_offline_ratio and not cfg.algo.replay:
        raise ValueError(f"transfer_offline_ratio={cfg.transfer_offline_ratio} draws that share of each replay batch "
                         "from the offline data: it needs algo.replay=true")
    if cfg.transfer_epsilon is not None and not (math.isfinite(cfg.transfer_epsilon)
                                                 and 0.0 <= cfg.transfer_epsilon <= 1.0):
        raise ValueError(f"transfer_epsilon must be null or a number in [0, 1], got {cfg.transfer_epsilon}")
    if cfg.transfer_epsilon is not None and not student.discrete:
        raise ValueError(f"transfer_epsilon sets a discrete student's starting ε; algo={cfg.algo.algo!r} explores "
                         "with action noise (algo.noise_sigma_init)")
    if cfg.transfer_epsilon is not None and cfg.transfer_epsilon < cfg.algo.eps_end:
        # ε anneals from the start down to algo.eps_end; it never rises
        raise ValueError(f"transfer_epsilon ({cfg.transfer_epsilon}) must be at least algo.eps_end "
                         f"({cfg.algo.eps_end}): ε anneals down from it")
    if cfg.transfer_random_frames is not None and (isinstance(cfg.transfer_random_frames, bool) or
                                                   not isinstance(cfg.transfer_random_frames, int) or
                                                   cfg.transfer_random_frames < 0):
        raise ValueError(f"transfer_random_frames must be null or an int >= 0, got {cfg.transfer_random_frames!r}")
    if getattr(cfg.algo, "actor_anchor", 0.0) and not starts_from_teacher(cfg):
        raise ValueError(f"algo.actor_anchor={cfg.algo.actor_anchor} holds the actor near its start from the "
                         f"teacher; this run's student has none (distill={cfg.distill}, transfer={cfg.transfer!r})")
    # A fine-tuning setting the command line gives for a student without a start would be ignored.
    fine_tuning = {"transfer_random_frames": "the random frames", "transfer_lr": "the learning rate",
                   "transfer_adam_eps": "Adam's ε", "transfer_offline_ratio": "the offline share"}
    given = [k for k in override_keys(overrides) if k in fine_tuning and cfg[k] is not None]
    if given and not starts_from_teacher(cfg):
        algo_key = {"transfer_random_frames": "init_random_frames"}.get(given[0], given[0].removeprefix("transfer_"))
        raise ValueError(f"{given[0]} sets {fine_tuning[given[0]]} of a student that starts from the teacher; "
                         f"this run's does not (distill={cfg.distill}, transfer={cfg.transfer!r}): set "
                         f"algo.{algo_key}")
    if cfg.distill and cfg.transfer != "paper":
        paper_only = [k for k in override_keys(overrides) if k in ("distill_rho", "distill_rho_per", "distill_init")]
        if paper_only:
            raise ValueError(f"{paper_only} configure transfer=paper (the Q_avg blend and its init); "
                             f"transfer={cfg.transfer!r} does not read them")
        if source_role(cfg.env.surrogate_source) != "student":
            raise ValueError(f"transfer={cfg.transfer!r} maps student states to the teacher's through φ_s: it needs "
                             "env.surrogate_source=student_abstracted, got "
                             f"{cfg.env.surrogate_source!r} (or use transfer=paper)")
    if cfg.student_reward == "env":
        if cfg.baseline not in ("automaton",):
            raise ValueError(f"student_reward=env is the automaton student's setting (the env's reward, ω in the "
                             f"state); baseline={cfg.baseline!r} defines its own reward")
        if cfg.distill and cfg.transfer != "paper":
            raise ValueError(f"student_reward=env is the paper's student setting; use it with transfer=paper, not "
                             f"transfer={cfg.transfer!r}")
    if cfg.baseline in ("no_automaton", "qas") and cfg.dfa_source != "learned":
        raise ValueError(f"baseline={cfg.baseline!r} uses no automaton; dfa_source does not apply")
    # A discrete network student of the paper's transfer then goes without a prior (the main
    # command on OfficeWorld's teacher map); an actor-critic one would start from noise.
    if (cfg.distill and cfg.transfer == "paper" and cfg.distill_init and not student.discrete
            and student.start_reads_phi("paper") and source_role(cfg.env.surrogate_source) != "student"):
        raise ValueError(f"distill_init=true for a {cfg.algo.algo} student fits its critic to the teacher's values "
                         "through φ_s of student states: it needs env.surrogate_source=student_abstracted, got "
                         f"{cfg.env.surrogate_source!r} (or set distill_init=false)")
    if cfg.loop.mode == "rounds":
        _check_rounds(cfg, student)
    if offline_ratio(cfg):
        _check_offline_replay(cfg, reference)
    if cfg.algo.algo not in cfg.env.frames:
        raise ValueError(f"env {cfg.env.name!r} has no student frame budget for algo={cfg.algo.algo!r} "
                         f"(env.frames has {sorted(cfg.env.frames)})")
    # A planned teacher runs no collector (its experience is rolled out whole), so its frames
    # need not be batches: the schema's env.teacher_frames=20000 is not a multiple of 64.
    collected = ("algo", "teacher") if cfg.distill and cfg.teacher_method == "qlearning" else ("algo",)
    for name in collected:
        total, batch = cfg[name].total_frames, cfg[name].frames_per_batch
        if total % batch:
            source = " (env.teacher_frames)" if name == "teacher" else ""
            warnings.warn(f"{name}.total_frames{source}={total} is not a multiple of {name}.frames_per_batch={batch}: "
                          f"the collector runs {-(-total // batch) * batch} frames", stacklevel=2)


def offline_ratio(cfg: Config) -> float:
    """The share of the student's replay batches drawn from the offline dataset:
    ``transfer_offline_ratio`` for a student that starts from the teacher (where set), else
    ``algo.offline_ratio``."""
    if starts_from_teacher(cfg) and cfg.transfer_offline_ratio is not None:
        return cfg.transfer_offline_ratio
    return cfg.algo.offline_ratio


def _check_offline_replay(cfg: Config, reference) -> None:
    """An offline share > 0: the student replays the offline dataset, relabelled by its DFA."""
    if cfg.baseline != "automaton":
        raise ValueError(f"an offline share of {offline_ratio(cfg)} replays the offline dataset relabelled by the "
                         f"student's DFA and product reward: baseline=automaton only, got baseline={cfg.baseline!r}")
    if cfg.student_reward != "product" or (cfg.distill and cfg.transfer == "paper"):
        raise ValueError(f"an offline share of {offline_ratio(cfg)} relabels the dataset with the product reward: "
                         "it needs student_reward=product and a transfer other than paper (whose loss reads the "
                         "teacher's Q_avg per sampled entry)")
    if "collect" not in method_stages(cfg):
        raise ValueError(f"an offline share of {offline_ratio(cfg)} replays the offline dataset, but with "
                         f"dfa_source={cfg.dfa_source} and distill={cfg.distill} this method collects none")
    if cfg.loop.mode != "once":
        raise ValueError("an offline share > 0 (algo.offline_ratio, transfer_offline_ratio) is a one-shot student's "
                         "replay (loop=once)")
    if not hasattr(reference, "dynamics"):
        raise ValueError(f"an offline share of {offline_ratio(cfg)} observes the dataset's positions through the "
                         f"built-in envs' observation tables; env {cfg.env.name!r} has none")


def _check_rounds(cfg: Config, student) -> None:
    """What ``loop.mode=rounds`` (``pipeline.rounds``) is built for: a tabular automaton student
    whose DFA is learned, started (with ``distill=true``) from a planned teacher's lifted table."""
    why = None
    if not student.tabular:
        why = (f"algo={cfg.algo.algo}: the loop hands a re-planned teacher to the entries of a table the student has "
               "not changed; a network student has no such entries (use loop=once, or algo=qlearning)")
    elif cfg.baseline not in ("automaton", "crm") or cfg.dfa_source != "learned":
        why = (f"baseline={cfg.baseline}, dfa_source={cfg.dfa_source}: the loop re-learns the DFA from the student's "
               "episodes (baseline=automaton or crm, dfa_source=learned)")
    elif cfg.distill and (cfg.transfer != "lifted" or cfg.teacher_method != "planning"):
        why = (f"transfer={cfg.transfer}, teacher_method={cfg.teacher_method}: the loop re-plans the teacher and "
               "re-lifts its table (transfer=lifted, teacher_method=planning), or runs without one (distill=false)")
    elif cfg.collapse_repeats:
        why = ("collapse_repeats=true: the loop checks the student's episodes against the DFA as the product env "
               "reads them, symbol by symbol")
    elif cfg.algo.target_update != "none":
        why = (f"algo.target_update={cfg.algo.target_update}: a hand-over writes the student's table, which a "
               "separate target copy would not follow until its next update (use algo.target_update=none)")
    elif cfg.loop.round_frames % cfg.algo.frames_per_batch:
        why = (f"loop.round_frames={cfg.loop.round_frames} is not a multiple of algo.frames_per_batch="
               f"{cfg.algo.frames_per_batch}: a round ends after whole collection batches")
    if why is not None:
        raise ValueError(f"loop.mode=rounds: {why}")


def _node_message(name: str, err: Exception) -> str:
    """A config class's validation message with the field named by its config key: ``algo.eps_end
    must …`` for ``QLearningConfig.eps_end must …``."""
    text, named = re.subn(r"^[A-Za-z]+Config\.", f"{name}.", str(err), count=1)
    return text if named else f"{name}: {text}"


def _takes_random_start(name: str) -> bool:
    try:
        inspect.signature(env_factory(name)).bind("student", batch_size=[1], seed=0, random_start=True)
    except TypeError:
        return False
    except ValueError:  # no signature to inspect (a builtin): the call itself will say
        return True
    return True


def _reference_env(cfg: Config):
    """One row of the student env, built by its factory; a user factory's failure names
    ``env.factory``."""
    try:
        return make_env(cfg.env.name)
    except (TypeError, ValueError, RuntimeError) as err:
        if cfg.env.factory is None:
            raise
        raise type(err)(f"env.factory={cfg.env.factory!r} (env {cfg.env.name!r}) cannot build the env: {err}") from err


def _unused_because(cfg: Config, artifact: str) -> str:
    """Why ``cfg``'s method never reads ``artifact`` (one of ``ARTIFACTS``)."""
    if artifact == "teacher.pt":
        return "distill=false trains no teacher and reads none"
    if artifact == "dfa.json":
        return (f"dfa_source={cfg.dfa_source} uses the env's true DFA" if cfg.dfa_source != "learned"
                else f"baseline={cfg.baseline} uses no automaton")
    return (f"with baseline={cfg.baseline}, dfa_source={cfg.dfa_source}, distill={cfg.distill} and "
            f"env.surrogate_source={cfg.env.surrogate_source} no stage reads the student's data")


def _check_state_abstraction(cfg: Config, continuous: bool) -> None:
    """Refuse a φ_s that does not fit the env's grid or maps every state to one abstract state:
    the surrogate, and so the teacher, would not know where the agent is."""
    phi_s, _ = default_abstractions(cfg.env.name, cfg.env.surrogate_source, factor=cfg.env.factor,
                                    grid_shape=cfg.env.grid_shape)
    coarsening = isinstance(phi_s, GridCoarsening)
    if coarsening and cfg.env.factor > min(phi_s.fine_shape):
        raise ValueError(f"env.factor={cfg.env.factor} does not fit the {phi_s.fine_shape[0]}×{phi_s.fine_shape[1]} "
                         f"grid of {cfg.env.name!r}: a coarse cell would be larger than the grid (at most "
                         f"{min(phi_s.fine_shape)})")
    if phi_s.size <= 1:
        option = (f"env.factor={cfg.env.factor}" if coarsening
                  else f"env.grid_shape={list(cfg.env.grid_shape)}" if continuous else "the env's abstractions()")
        raise ValueError(f"{option} maps every state of {cfg.env.name!r} to one abstract state ({phi_s!r}): the "
                         "surrogate and its teacher would not know where the agent is")


def starts_from_teacher(cfg: Config) -> bool:
    """Whether the student starts from the teacher's values: ``transfer=lifted``, or
    ``transfer=paper`` with ``distill_init`` where that start exists (its ``Q_avg`` init for a
    table; the table lifted through φ_s for a network, which needs a ``student_abstracted``
    surrogate: a teacher map's states have no φ_s to lift through)."""
    if not cfg.distill or cfg.transfer == "advice" or (cfg.transfer == "paper" and not cfg.distill_init):
        return False
    spec = algorithm(cfg.algo.algo, "algo.algo")
    return (cfg.transfer == "lifted" or not spec.start_reads_phi("paper")
            or source_role(cfg.env.surrogate_source) == "student")


def env_name(cfg: Config) -> str:
    """``cfg.env.name``, registered: an env yaml's ``factory:`` is registered on first use, so a
    stage called alone (``stages.collect(cfg)`` in a fresh process) knows the user's env."""
    if cfg.env.factory is not None:
        register_factory(cfg.env.name, cfg.env.factory)
    return cfg.env.name


def register_factory(name: str, path: str) -> None:
    """Register the factory that the env yaml's ``factory:`` names (a student-only env) as ``name``.

    A module that registers its env itself (``register_env(name, factory, roles=...)`` when
    imported, e.g. to declare a teacher map) keeps its registration if it is of the same factory.

    Example:
        >>> from torchrl_automaton.pipeline.config import register_factory
        >>> register_factory("officeworld", "torchrl_automaton.envs.officeworld:make")  # the same: nothing to do
        >>> register_factory("my_env", "my_package.nowhere:make_env")  # doctest: +ELLIPSIS
        Traceback (most recent call last):
        ...
        ValueError: env.factory='my_package.nowhere:make_env': cannot import 'my_package.nowhere' ...
    """
    if not isinstance(path, str):
        raise TypeError(f"env.factory must be a dotted path 'package.module:function', got {type(path).__name__}")
    try:
        factory = load_factory(path)
    except (TypeError, ValueError) as err:
        raise ValueError(f"env.factory={path!r}: {err}") from err
    if name in registered_envs():
        if env_factory(name) is not factory:
            raise ValueError(f"env.name={name!r} is already registered to another factory than env.factory={path!r}; "
                             "give the user env another name")
        return
    register_env(name, factory)


def sample_rho(rho: float, per: str, cfg: TrainConfig) -> float:
    """The estimator's ρ (β decays per *sampled* replay entry) for a ``distill_rho`` stated per
    ``per`` ∈ {``"sample"``, ``"visit"``}. With replay every env frame is sampled
    ``utd · batch_size / frames_per_batch`` times on average (8 for the DQN config), so a
    per-visit decay ρ needs ``ρ ** (1 / that)`` per sample; without replay each frame is trained
    on ``utd`` times (once for the tabular config: the two are the same)."""
    samples_per_visit = cfg.utd * cfg.batch_size / cfg.frames_per_batch if cfg.replay else float(cfg.utd)
    return rho if per == "sample" else rho ** (1.0 / samples_per_visit)


def unknown_keys(node: Any, schema: type, prefix: str = "") -> list[str]:
    """The dotted keys of ``node`` that the dataclass ``schema`` (and its nested ones) lacks;
    ``env.frames`` may only name algorithms."""
    known = {f.name: f for f in dataclasses.fields(schema)}
    out = []
    for key in node:
        name = f"{prefix}{key}"
        if key not in known:
            out.append(name)
            continue
        child = OmegaConf.get_type(node, key) if OmegaConf.is_config(node[key]) else None
        if child is not None and dataclasses.is_dataclass(child):
            out += unknown_keys(node[key], child, f"{name}.")
        elif name == "env.frames":
            out += [f"env.frames.{algo}" for algo in node[key] if algo not in registered_algorithms()]
    return out


def override_keys(overrides: Sequence[str]) -> list[str]:
    """The keys that command-line overrides set (``+key=v``, ``key=v``, ``~key``)."""
    return [o.split("=", 1)[0].lstrip("+~") for o in overrides]


def same_run(stored: Any, current: Any, default: Any) -> bool:
    """Whether a finished run's stored config is this one. A key the stored config lacks is a
    field added since; it matches when this run leaves it at its default (which keeps the old
    behaviour), so a sweep restarted on newer code does not redo finished runs."""
    if not isinstance(current, dict):
        return stored == current
    if not isinstance(stored, dict) or set(stored) - set(current):
        return False
    default = default if isinstance(default, dict) else {}
    return all(same_run(stored[k], v, default.get(k)) if k in stored else (k in default and v == default[k])
               for k, v in current.items())


def run_identity(config: Any) -> Any:
    """``config`` without ``env.frames``, for ``same_run``: it holds every algo's budget, and this
    run's own is already resolved into ``algo.total_frames``; another algo's budget changes
    nothing here (a DQN budget raised once made a sweep redo finished tabular runs). Without
    distillation there is no surrogate and no teacher, so their settings (φ_s included) and the
    transfer's change nothing either (nor ``algo.actor_start`` or ``algo.prior_steps``); nor does an unset
    ``env.factory`` (a built-in domain), nor, in the ``algo`` and ``teacher`` nodes, a field of
    another algorithm. A config stored before the
    ``reward`` node existed has its coefficients moved there from ``env``; a DQN config stored
    before ``algo.prior_steps`` fitted its prior in 3,000 steps."""
    if not isinstance(config, dict) or not isinstance(config.get("env"), dict):
        return config
    if "reward" not in config:  # stored before the reward node: its coefficients sat in env
        # k was 1 before shaping_scale existed; accept and dead were the fixed ±1
        moved = {"accept": 1.0, "dead": -1.0, "shaping_scale": 1.0} | {
            k: config["env"][k] for k in REWARD_KEYS_BEFORE if k in config["env"]}
        config = {**config, "reward": moved, "env": {k: v for k, v in config["env"].items()
                                                      if k not in REWARD_KEYS_BEFORE}}
    teacherless = config.get("distill") is False
    skip = ({"teacher_method", "transfer", "transfer_epsilon", "transfer_random_frames", "transfer_lr",
             "transfer_offline_ratio", "transfer_adam_eps", "teacher",
             "surrogate"}
            if teacherless else set())
    skip_env = {"frames"} | ({"surrogate_source", "factor", "grid_shape", "teacher_frames", "teacher_lr"}
                             if teacherless else set())
    if config["env"].get("factory") is None:  # a built-in domain: the same run as before env.factory existed
        skip_env.add("factory")
    identity = {**{k: v for k, v in config.items() if k not in skip},
                "env": {k: v for k, v in config["env"].items() if k not in skip_env}}
    for node in ("algo", "teacher"):
        # Configs stored before each algorithm had its own node hold every algorithm's fields;
        # the others' change nothing here.
        if isinstance(identity.get(node), dict) and identity[node].get("algo") in registered_algorithms():
            own = {f.name for f in dataclasses.fields(algorithm(identity[node]["algo"]).config)}
            identity[node] = {k: v for k, v in identity[node].items() if k in own}
    if teacherless and isinstance(identity.get("algo"), dict):  # no teacher to start the actor or the network from
        identity["algo"] = {k: v for k, v in identity["algo"].items() if k not in ("actor_start", "prior_steps")}
    elif isinstance(identity.get("algo"), dict) and identity["algo"].get("algo") == "dqn":
        # stored before algo.prior_steps: the network's prior was fitted in 3,000 steps
        identity["algo"] = {"prior_steps": PRIOR_STEPS_BEFORE, **identity["algo"]}
    if config.get("teacher_method") == "planning" and isinstance(identity.get("teacher"), dict):
        # A planned teacher reads γ, its ε and frames of experience and its evaluation, not the
        # Q-learning teacher's training schedule (its update batch changed 1 → 64 on 2026-12-20).
        identity["teacher"] = {k: v for k, v in identity["teacher"].items() if k not in PLANNING_UNREAD}
    return identity


#: a DQN student's prior-fit steps before ``algo.prior_steps`` existed (2026-12-22)
PRIOR_STEPS_BEFORE = 3000

#: the teacher fields value iteration and its rolled-out experience never read (stages.teacher)
PLANNING_UNREAD = ("batch_size", "lr", "eps_init", "eps_frames", "eval_every", "frames_per_batch", "replay",
                   "buffer_size", "utd", "target_update", "hard_update_period", "q_init")
