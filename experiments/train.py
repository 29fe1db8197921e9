"""The whole pipeline (DESIGN.md, "The pipeline"), from the command line.

    python experiments/train.py                                  # OfficeWorld, DQN student, distillation
    python experiments/train.py env=dungeon_quest algo=qlearning distill=false seed=3
    python experiments/train.py baseline=qas distill=false       # or crm / no_automaton
    python experiments/train.py dfa_source=ground_truth          # ablation: the env's true DFA
    python experiments/train.py --multirun env=officeworld,dungeon_quest distill=true,false seed=0,1,2

Stages, each writing its artifact into the Hydra run directory
(``outputs/train/<env>/<algo>-<baseline>-distill_<distill>/seed<seed>/`` by default):

1. collect labelled episodes in the student env → ``dataset/``, ``dataset_summary.json``;
2. traces → RPNI → ``dfa.json``, ``dfa.dot``, ``dfa.png`` (compared with the true task DFA);
3. the surrogate teacher MDP from transition counts → ``surrogate_model.pt``;
4. a tabular teacher in surrogate ⊗ DFA → ``teacher.pt``, ``teacher_metrics.csv``,
   ``teacher_curves.png``; its experience → ``automaton_q.pt`` and ``automaton_q.txt``;
5. the student in env ⊗ DFA (DistillationEstimator when ``distill=true``) → ``student.pt``,
   ``student_metrics.csv``, ``curves.png``, the resumable ``student_checkpoint.pt``;
6. ``summary.json`` (final figures and the code's git commit; same code, config and seed ⇒ identical file) and
   ``timings.json`` (wall clock per stage), plus the torchrl logger's files under ``logs/``.

Stages a method does not need are skipped (no surrogate or teacher without distillation, no
data or DFA for ``no_automaton``/``qas`` or with ``dfa_source=ground_truth`` and no distillation).
``dataset_path=``, ``dfa_path=`` and ``teacher_path=`` reuse an earlier run's artifacts;
``stop_after=surrogate`` ends after stage 3 (the automaton-learning half alone);
``resume=true`` continues an interrupted run in its run directory from the last student
checkpoint; ``skip_done=true`` returns at once where the run directory's ``summary.json``
already holds this configuration (a re-launched sweep runs only what is missing).
"""

from __future__ import annotations

import csv
import dataclasses
import io
import json
import subprocess
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import hydra
import torch
from hydra.core.config_store import ConfigStore
from hydra.core.hydra_config import HydraConfig
from omegaconf import MISSING, OmegaConf

from torchrl_automaton._atomic import torch_save_atomic, write_atomic
from torchrl_automaton.automata import DFA, rpni
from torchrl_automaton.data import BehaviourConfig, OfflineDataset, collect_dataset
from torchrl_automaton.envs import ENV_NAMES, make_env
from torchrl_automaton.objectives import (
    AutomatonQ,
    DistillationDDPGLoss,
    DistillationDQNLoss,
    DistillationTD3Loss,
    fit_actor_prior,
    fit_critic_prior,
    fit_q_prior,
    init_table_from_automaton_q,
)
from torchrl_automaton.surrogate import SurrogateEnv, build_surrogate, source_role, success_probability
from torchrl_automaton.trainers import TrainConfig, build_agent, make_agent_env, train
from torchrl_automaton.trainers.curves import plot_runs

BASELINES = ("automaton", "crm", "no_automaton", "qas")
DFA_SOURCES = ("learned", "ground_truth")
STAGES = ("collect", "rpni", "surrogate", "teacher", "student")
LOGGERS = ("csv", "tensorboard", "none")
DISTILLATION_LOSSES = {"qlearning": DistillationDQNLoss, "dqn": DistillationDQNLoss,
                       "ddpg": DistillationDDPGLoss, "td3": DistillationTD3Loss}

# `eps_frames: ${fraction:${.total_frames},0.5}` in the algo configs.
OmegaConf.register_new_resolver("fraction", lambda total, share: int(total * share), replace=True)


@dataclass
class EnvConfig:
    name: str = MISSING
    time_limit: int | None = None          # the student env's; null: the env's default
    step_cost: float = 0.01                # product-reward cost per non-terminal step
    shaping: bool = True                   # product reward: potential shaping from the DFA
    random_start: bool = False             # training rows start anywhere (evaluation: the map's start)
    surrogate_source: str = "teacher_env"  # teacher_env | student_abstracted
    factor: int = 2                        # φ_s of student_abstracted (grid coarsening)
    grid_shape: list[int] = field(default_factory=lambda: [5, 5])  # φ_s of a continuous env
    teacher_frames: int = 20_000
    teacher_lr: float = 0.5                # the tabular teacher's α; smaller in a stochastic surrogate
    frames: dict[str, int] = field(default_factory=dict)  # student frames per algo


@dataclass
class DatasetConfig:
    episodes: int = 2000
    batch_size: int = 1024
    explorer_fraction: float = 0.75
    epsilon: float = 0.3


@dataclass
class SurrogateConfig:
    episodes: int = 2000
    alpha: float = 0.0
    support: str = "observed"


@dataclass
class Config:
    env: EnvConfig = field(default_factory=EnvConfig)
    algo: TrainConfig = field(default_factory=TrainConfig)
    teacher: TrainConfig = field(default_factory=TrainConfig)
    seed: int = 0
    baseline: str = "automaton"
    distill: bool = True
    distill_rho: float = 0.99
    distill_init: bool = True
    dfa_source: str = "learned"
    dataset: DatasetConfig = field(default_factory=DatasetConfig)
    collapse_repeats: bool = False
    surrogate: SurrogateConfig = field(default_factory=SurrogateConfig)
    dataset_path: str | None = None
    dfa_path: str | None = None
    teacher_path: str | None = None
    stop_after: str | None = None
    logger: str = "csv"
    checkpoint_every: int = 50_000
    resume: bool = False
    skip_done: bool = False
    progress: bool = True


ConfigStore.instance().store(name="train_schema", node=Config)


def check(cfg: Config) -> None:
    """Refuse combinations that would silently run something else than asked."""
    for name, value, choices in (("baseline", cfg.baseline, BASELINES), ("dfa_source", cfg.dfa_source, DFA_SOURCES),
                                 ("logger", cfg.logger, LOGGERS), ("env.name", cfg.env.name, ENV_NAMES)):
        if value not in choices:
            raise ValueError(f"{name} must be one of {list(choices)}, got {value!r}")
    if cfg.stop_after is not None and cfg.stop_after not in STAGES[:-1]:
        raise ValueError(f"stop_after must be one of {list(STAGES[:-1])} or null, got {cfg.stop_after!r}")
    if cfg.distill and cfg.baseline != "automaton":
        raise ValueError(f"distill=true distils into the automaton student; baseline={cfg.baseline!r} needs "
                         "distill=false")
    if cfg.baseline in ("no_automaton", "qas") and cfg.dfa_source != "learned":
        raise ValueError(f"baseline={cfg.baseline!r} uses no automaton; dfa_source does not apply")
    if (cfg.distill and cfg.distill_init and cfg.algo.algo in ("ddpg", "td3")
            and source_role(cfg.env.surrogate_source) != "student"):
        raise ValueError(f"distill_init=true for a {cfg.algo.algo} student fits its critic to the teacher's values "
                         "through φ_s of student states: it needs env.surrogate_source=student_abstracted, got "
                         f"{cfg.env.surrogate_source!r} (or set distill_init=false)")
    for name in ("algo", "teacher"):
        OmegaConf.to_object(cfg[name]).validate()
    if cfg.algo.algo not in cfg.env.frames:
        raise ValueError(f"env {cfg.env.name!r} has no student frame budget for algo={cfg.algo.algo!r} "
                         f"(env.frames has {sorted(cfg.env.frames)})")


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
    nothing here (a DQN budget raised once made a sweep redo finished tabular runs)."""
    if not isinstance(config, dict) or not isinstance(config.get("env"), dict):
        return config
    return {**config, "env": {k: v for k, v in config["env"].items() if k != "frames"}}


def code_version(root: Path = Path(__file__).resolve().parent.parent) -> dict[str, Any]:
    """The git commit of the checkout at ``root`` and whether its tracked code differs from it.

    ``{"commit": None, "modified": None}`` outside a git checkout (or without git). Stored in
    ``summary.json``, so that the report can tell when one table mixes runs of several versions.
    """
    def git(*args: str) -> str:
        return subprocess.run(["git", *args], cwd=root, capture_output=True, text=True, check=True,
                              timeout=30).stdout.strip()

    try:
        commit = git("rev-parse", "HEAD")
        changed = git("status", "--porcelain", "--untracked-files=no", "--", "torchrl_automaton", "experiments", "conf")
    except (OSError, subprocess.SubprocessError):
        return {"commit": None, "modified": None}
    return {"commit": commit, "modified": bool(changed)}


def write_json(path: Path, data: dict) -> None:
    write_atomic(path, (json.dumps(data, indent=1, sort_keys=True) + "\n").encode())


def write_csv(path: Path, rows: list[dict[str, float]]) -> None:
    stream = io.StringIO()
    writer = csv.DictWriter(stream, fieldnames=list(rows[0]))
    writer.writeheader()
    writer.writerows(rows)
    write_atomic(path, stream.getvalue().encode())


def make_logger(kind: str, out: Path, name: str):
    if kind == "none":
        return None
    if kind == "tensorboard":
        try:
            import tensorboard  # noqa: F401
        except ImportError as err:
            raise ValueError("logger=tensorboard needs the tensorboard package "
                             "(pip install -e '.[tensorboard]')") from err
        from torchrl.record.loggers import TensorboardLogger

        return TensorboardLogger(exp_name=name, log_dir=str(out / "logs"))
    from torchrl.record.loggers import CSVLogger

    return CSVLogger(exp_name=name, log_dir=str(out / "logs"))


def curve_figures(metrics: list[dict[str, float]], threshold: float = 0.9) -> dict[str, float | None]:
    """Frames to the first evaluation at ``threshold`` success, final figures and the normalised
    area under the success curve (trapezoids over frames)."""
    frames = [m["frames"] for m in metrics]
    success = [m["success_rate"] for m in metrics]
    area = sum((f1 - f0) * (s0 + s1) / 2 for f0, f1, s0, s1 in zip(frames, frames[1:], success, success[1:]))
    first = next((f for f, s in zip(frames, success) if s >= threshold), None)
    return {"frames_to_90": first, "success_auc": area / frames[-1] if frames[-1] else 0.0, **metrics[-1]}


@hydra.main(version_base="1.3", config_path="../conf", config_name="train")
def main(cfg: Config) -> dict:
    torch.set_num_threads(1)  # batched envs on 2 cores: ~15× faster than the default threads
    check(cfg)
    out = Path(HydraConfig.get().runtime.output_dir)
    checkpoint = out / "student_checkpoint.pt"
    if cfg.resume:
        # The stages before the student are deterministic; reuse what the interrupted run wrote.
        reuse = {"dataset_path": out / "dataset", "dfa_path": out / "dfa.json", "teacher_path": out / "teacher.pt"}
        for key, path in reuse.items():
            if getattr(cfg, key) is None and path.exists():
                setattr(cfg, key, str(path))
    seconds: dict[str, float] = {}
    summary: dict[str, Any] = {"config": OmegaConf.to_container(cfg, resolve=True)}
    for key in ("dataset_path", "dfa_path", "teacher_path", "resume", "progress", "checkpoint_every", "logger"):
        summary["config"].pop(key)  # where artifacts come from and how runs are logged change no number
    summary["config"].pop("skip_done")
    if cfg.skip_done and (out / "summary.json").exists():
        done = json.loads((out / "summary.json").read_text())
        # The defaults as JSON would store them; OmegaConf.structured(Config) cannot resolve this
        # module's annotations inside a joblib worker, where the script is not __main__.
        defaults = json.loads(json.dumps(dataclasses.asdict(Config())))
        if same_run(run_identity(done.get("config")), run_identity(summary["config"]), run_identity(defaults)):
            print(f"skip_done: {out} already holds this configuration's summary.json")
            return done
    summary["code"] = code_version()
    env_kwargs = {} if cfg.env.time_limit is None else {"time_limit": cfg.env.time_limit}
    reference = make_env(cfg.env.name, **env_kwargs)  # one row: the true DFA, dataset checks, observations
    truth = reference.task_dfa()
    automaton_method = cfg.baseline in ("automaton", "crm")
    if cfg.stop_after is not None:
        stages = list(STAGES[:STAGES.index(cfg.stop_after) + 1])
    else:
        learned = automaton_method and cfg.dfa_source == "learned"
        abstracted = source_role(cfg.env.surrogate_source) == "student"
        stages = [stage for stage, needed in (("collect", learned or (cfg.distill and abstracted)), ("rpni", learned),
                                               ("surrogate", cfg.distill), ("teacher", cfg.distill), ("student", True))
                  if needed]
    behaviour = BehaviourConfig(cfg.dataset.explorer_fraction, cfg.dataset.epsilon)

    # 1. offline data from the student env
    dataset = None
    if "collect" in stages:
        start = time.perf_counter()
        if cfg.dataset_path is not None:
            dataset = OfflineDataset.load(cfg.dataset_path, env=reference)
        else:
            dataset = collect_dataset(cfg.env.name, "student", cfg.dataset.episodes, batch_size=cfg.dataset.batch_size,
                                      behaviour=behaviour, seed=cfg.seed, path=out / "dataset", **env_kwargs)
        data_summary = dataset.summary()
        write_json(out / "dataset_summary.json", data_summary.to_dict())
        summary["dataset"] = data_summary.to_dict()
        seconds["collect"] = time.perf_counter() - start
        print(f"[collect] {data_summary}".replace("\n", "\n          "))

    # 2. the task automaton
    dfa = truth  # replaced by the learned DFA unless dfa_source=ground_truth
    if "rpni" in stages:
        start = time.perf_counter()
        if cfg.dfa_path is not None:
            learned = DFA.load(cfg.dfa_path)
        else:
            learned = rpni(dataset.traces(collapse_repeats=cfg.collapse_repeats), alphabet_size=len(dataset.alphabet),
                           alphabet=dataset.alphabet)
        learned.save(out / "dfa.json")
        (out / "dfa.dot").write_text(learned.to_dot())
        learned.draw(out / "dfa.png")
        counterexample = learned.equivalent(truth)
        summary["dfa"] = {"states": learned.num_states, "true_states": truth.num_states,
                          "equivalent_to_truth": counterexample is None, "counterexample": counterexample}
        seconds["rpni"] = time.perf_counter() - start
        verdict = "equivalent to the ground truth" if counterexample is None else \
            f"differs from the ground truth on {[learned.alphabet[a] for a in counterexample]}"
        print(f"[rpni] {learned.num_states} states ({truth.num_states} in the true task DFA), {verdict}")
        if cfg.dfa_source == "learned":
            dfa = learned

    # 3. the surrogate teacher MDP
    model = None
    if "surrogate" in stages:
        start = time.perf_counter()
        source = cfg.env.surrogate_source
        surrogate_data = dataset if source_role(source) == "student" else collect_dataset(
            cfg.env.name, "teacher", cfg.surrogate.episodes, batch_size=cfg.dataset.batch_size, behaviour=behaviour,
            seed=cfg.seed)
        surrogate = build_surrogate(cfg.env.name, source, dataset=surrogate_data, seed=cfg.seed,
                                    alpha=cfg.surrogate.alpha, support=cfg.surrogate.support,
                                    factor=cfg.env.factor, grid_shape=cfg.env.grid_shape)
        model, teacher_time_limit = surrogate.model, surrogate.time_limit
        model.save(out / "surrogate_model.pt")
        summary["surrogate"] = {"source": source, "states": model.num_states, "actions": model.num_actions,
                                "transitions": int(model.counts.sum()), "time_limit": teacher_time_limit}
        seconds["surrogate"] = time.perf_counter() - start
        print(f"[surrogate] {source}: {model.num_states} abstract states × {model.num_actions} actions, "
            f"{int(model.counts.sum()):,} transitions counted")

    # 4. the teacher in surrogate ⊗ DFA, and its automaton-level Q table
    automaton_q = None
    if "teacher" in stages:
        start = time.perf_counter()
        if cfg.teacher_path is not None:
            saved = torch.load(cfg.teacher_path, map_location="cpu", weights_only=False)
            automaton_q = AutomatonQ.from_state_dict(saved["automaton_q"], source=cfg.teacher_path)
            teacher_metrics, teacher_table = saved["metrics"], saved.get("table")
            teacher_success = saved.get("success")
        else:
            teacher_cfg = dataclasses.replace(OmegaConf.to_object(cfg.teacher), baseline="no_distill", seed=cfg.seed,
                                              progress=cfg.progress)

            def teacher_env(batch_size: int, seed: int):
                env = SurrogateEnv(model, time_limit=teacher_time_limit, batch_size=[batch_size], seed=seed)
                return make_agent_env(env, teacher_cfg, dfa, step_cost=cfg.env.step_cost, shaping=cfg.env.shaping)

            teacher = train(teacher_env, teacher_cfg, eval_reward_key="reward",
                            logger=make_logger(cfg.logger, out, "teacher"), description="teacher")
            automaton_q = AutomatonQ.from_experience(teacher.replay_buffer[:], teacher.agent.policy[0],
                                                     dfa.num_states, dfa.alphabet_size, alphabet=dfa.alphabet)
            teacher_metrics = teacher.metrics
            teacher_table = teacher.agent.policy[0].module.table.detach().clone()
            # Exact, not from a few greedy episodes: the surrogate is a known MDP.
            start_law = model.start_distribution()
            teacher_success = {
                "exact": float(start_law @ success_probability(
                    model, dfa, teacher_time_limit, teacher_table.argmax(-1))[:, 0]),
                "optimal": float(start_law @ success_probability(model, dfa, teacher_time_limit)[:, 0])}
            torch_save_atomic({"loss": teacher.agent.loss.state_dict(), "automaton_q": automaton_q.state_dict(),
                               "table": teacher_table, "success": teacher_success,
                               "metrics": teacher_metrics, "config": dataclasses.asdict(teacher_cfg)},
                              out / "teacher.pt")
        if automaton_q.num_states != dfa.num_states or automaton_q.alphabet_size != dfa.alphabet_size:
            raise ValueError(f"the teacher's AutomatonQ is {automaton_q.num_states}×{automaton_q.alphabet_size} but "
                             f"the DFA has {dfa.num_states} states × {dfa.alphabet_size} symbols (teacher_path from "
                             "another DFA?)")
        automaton_q.save(out / "automaton_q.pt")
        (out / "automaton_q.txt").write_text(automaton_q.to_table(dfa.alphabet) + "\n")
        write_csv(out / "teacher_metrics.csv", teacher_metrics)
        plot_runs({"teacher": teacher_metrics}, out / "teacher_curves.png", f"teacher in the {cfg.env.name} surrogate")
        summary["teacher"] = curve_figures(teacher_metrics)
        exact = ""
        if teacher_success is not None:
            summary["teacher"]["success_exact"] = round(teacher_success["exact"], 4)
            summary["teacher"]["success_optimal"] = round(teacher_success["optimal"], 4)
            exact = f" (exactly {teacher_success['exact']:.1%}; the surrogate allows {teacher_success['optimal']:.1%})"
        seconds["teacher"] = time.perf_counter() - start
        print(f"[teacher] greedy success in the surrogate {teacher_metrics[-1]['success_rate']:.0%}{exact}\n"
              f"{automaton_q}")

    # 5. the student in the real env
    if "student" in stages:
        start = time.perf_counter()
        trainer_baseline = {"automaton": "distill" if cfg.distill else "no_distill"}.get(cfg.baseline, cfg.baseline)
        student_cfg = dataclasses.replace(OmegaConf.to_object(cfg.algo), baseline=trainer_baseline, seed=cfg.seed,
                                          progress=cfg.progress)

        def student_env(batch_size: int, seed: int):
            # Only the training rows start anywhere; evaluation (seed + 1) starts at the map's start.
            start_anywhere = {"random_start": True} if cfg.env.random_start and seed == student_cfg.seed else {}
            base = make_env(cfg.env.name, batch_size=[batch_size], seed=seed, **env_kwargs, **start_anywhere)
            if not automaton_method:
                return make_agent_env(base, student_cfg)
            return make_agent_env(base, student_cfg, dfa, step_cost=cfg.env.step_cost,
                                  shaping=cfg.env.shaping)

        loss_cls, loss_kwargs = None, None
        if cfg.distill:
            loss_cls = DISTILLATION_LOSSES[student_cfg.algo]
            loss_kwargs = {"automaton_q": automaton_q, "rho": cfg.distill_rho}
        torch.manual_seed(student_cfg.seed)
        env = student_env(student_cfg.num_envs, student_cfg.seed)
        agent = build_agent(env, student_cfg, loss_cls=loss_cls, loss_kwargs=loss_kwargs)
        if cfg.distill and cfg.distill_init and student_cfg.algo == "qlearning":
            # Paper §4.3: the student's Q-table starts from the teacher's automaton-level values.
            init_table_from_automaton_q(agent.policy[0].module, automaton_q)
        elif cfg.distill and cfg.distill_init and (student_cfg.algo in ("ddpg", "td3") or (
                student_cfg.algo == "dqn" and source_role(cfg.env.surrogate_source) == "student")):
            # The network students start from the teacher's table lifted through φ_s (and φ_a): a DQN
            # network fitted to it, an actor-critic's critic fitted to it and its actor greedy on that.
            # A teacher_env surrogate's states are another map's cells, with no φ_s to lift through
            # (ddpg/td3 refuse it up front; a DQN student then starts from its initialisation).
            if teacher_table is None:
                raise ValueError(f"{cfg.teacher_path} holds no 'table' (written by an older train.py): "
                                 "rerun the teacher stage or set distill_init=false")
            positions = dataset.steps["position"]
            observation, cells = reference.dynamics.observe(positions), model.state_abstraction()(positions)
            if student_cfg.algo == "dqn":
                mse = fit_q_prior(agent.loss, observation, cells, teacher_table,
                                  action_abstraction=model.action_abstraction(), seed=cfg.seed)
                summary["q_prior"] = {"mse": round(mse, 6), "states": positions.shape[0]}
                print(f"[student] Q-network prior fitted to the teacher's lifted table (MSE {mse:.2g})")
            else:
                mse = fit_critic_prior(agent.loss, observation, cells, teacher_table, env.action_spec_unbatched,
                                       action_abstraction=model.action_abstraction(), seed=cfg.seed)
                actor_q = fit_actor_prior(agent.loss, observation, cells, dfa.num_states, seed=cfg.seed)
                summary["critic_prior"] = {"mse": round(mse, 6), "states": positions.shape[0],
                                           "actor_q": round(actor_q, 4)}
                print(f"[student] critic prior fitted to the teacher's lifted table (MSE {mse:.2g}); "
                      f"actor greedy on it (mean Q {actor_q:.3f})")
        student = train(env, student_cfg, eval_env=student_env(student_cfg.eval_episodes, student_cfg.seed + 1),
                        agent=agent, logger=make_logger(cfg.logger, out, "student"), description="student",
                        checkpoint_path=checkpoint, checkpoint_every=cfg.checkpoint_every, resume=cfg.resume)
        torch_save_atomic({"loss": student.agent.loss.state_dict(), "config": dataclasses.asdict(student_cfg)},
                          out / "student.pt")
        write_csv(out / "student_metrics.csv", student.metrics)
        label = f"{student_cfg.algo} {cfg.baseline}" + (" + distillation" if cfg.distill else "")
        plot_runs({label: student.metrics}, out / "curves.png", f"{cfg.env.name}: student")
        summary["student"] = curve_figures(student.metrics)
        seconds["student"] = time.perf_counter() - start
        final = student.final
        print(f"[student] {final['success_rate']:.0%} greedy success after {student.frames:,} frames, "
            f"{final['steps_per_episode']:.1f} steps per episode")

    write_json(out / "summary.json", summary)
    write_json(out / "timings.json", {k: round(v, 3) for k, v in seconds.items()})
    print(report_paragraph(cfg, summary, seconds, out))
    return summary


def report_paragraph(cfg: Config, summary: dict, seconds: dict[str, float], out: Path) -> str:
    """The end-of-run report: what was learned, how well the student did, where it all is."""
    parts = []
    if "dataset" in summary:
        parts.append(f"{summary['dataset']['episodes']:,} offline episodes ({summary['dataset']['steps']:,} frames)")
    if "dfa" in summary:
        parts.append(f"a {summary['dfa']['states']}-state DFA "
                     f"({'equivalent to' if summary['dfa']['equivalent_to_truth'] else 'different from'} the true one)")
    if "teacher" in summary:
        parts.append(f"a teacher at {summary['teacher']['success_rate']:.0%} success in the surrogate")
    if "student" in summary:
        student = summary["student"]
        reached = (f"first reached 90% at {student['frames_to_90']:,} frames" if student["frames_to_90"] is not None
                   else "never reached 90%")
        method = cfg.baseline + (" + distillation" if cfg.distill else "")
        parts.append(f"a {cfg.algo.algo} student ({method}) at {student['success_rate']:.0%} greedy success after "
                     f"{student['frames']:,} frames ({reached}; {student['steps_per_episode']:.1f} steps per episode)")
    written = sorted(p.name + ("/" if p.is_dir() else "") for p in out.iterdir() if p.name != ".hydra")
    timing = ", ".join(f"{k} {v:.0f} s" for k, v in seconds.items())
    return (f"{cfg.env.name}, seed {cfg.seed}: " + "; ".join(parts) + f". Took {sum(seconds.values()):.0f} s "
            f"({timing}). Wrote {out}: {', '.join(written)}.")


if __name__ == "__main__":
    main()
