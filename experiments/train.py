"""The whole pipeline (DESIGN.md, "The pipeline"), from the command line.

    python experiments/train.py                                  # OfficeWorld, DQN student, distillation
    python experiments/train.py env=dungeon_quest transfer=lifted       # or transfer=advice
    python experiments/train.py env=dungeon_quest algo=qlearning distill=false seed=3
    python experiments/train.py baseline=qas distill=false       # or crm / no_automaton
    python experiments/train.py dfa_source=ground_truth          # ablation: the env's true DFA
    python experiments/train.py --multirun env=officeworld,dungeon_quest distill=true,false seed=0,1,2

Stages, each writing its artifact into the Hydra run directory
(``outputs/train/<env>/<algo>-<baseline>-distill_<distill>/seed<seed>/`` by default):

1. collect labelled episodes in the student env → ``dataset/``, ``dataset_summary.json``;
2. traces → RPNI → ``dfa.json``, ``dfa.dot``, ``dfa.png`` (compared with the true task DFA);
3. the surrogate teacher MDP from transition counts → ``surrogate_model.pt``;
4. a tabular teacher in surrogate ⊗ DFA, planned by value iteration (``teacher_method=planning``,
   the default) or learned by Q-learning (``teacher_method=qlearning``, the paper's) →
   ``teacher.pt``, ``teacher_metrics.csv`` (and a learned teacher's ``teacher_curves.png``); its
   experience → ``automaton_q.pt`` and ``automaton_q.txt``;
5. the student in env ⊗ DFA, with the teacher's knowledge when ``distill=true`` by the
   ``transfer`` mode: ``lifted`` (the teacher's table through φ_s as the start: the tabular
   student's table, a DQN network or a DDPG/TD3 critic fitted to it), ``advice`` (potential-based
   advice Φ = V_T(φ_s(s), ω) added to the reward) or ``paper`` (the default: the
   DistillationEstimator's ``Q_avg`` blend + init, §4.3) → ``student.pt``, ``student_metrics.csv``, ``curves.png``, the
   resumable ``student_checkpoint.pt``;
6. ``summary.json`` (final figures and the code's git commit; same code, config and seed ⇒ identical file) and
   ``timings.json`` (wall clock per stage), plus the torchrl logger's files under ``logs/``.

Stages a method does not need are skipped (no surrogate or teacher without distillation, no
data or DFA for ``no_automaton``/``qas`` or with ``dfa_source=ground_truth`` and no distillation).
``dataset_path=``, ``dfa_path=`` and ``teacher_path=`` reuse an earlier run's artifacts;
``stop_after=surrogate`` ends after stage 3 (the automaton-learning half alone);
``resume=true`` continues an interrupted run in its run directory from the last student
checkpoint; ``skip_done=true`` returns at once where the run directory's ``summary.json``
already holds this configuration (a re-launched sweep runs only what is missing). The whole
config is validated before the first stage; a run holds its directory alone (``.lock``) and
records what it is in ``run.json``, which resume checks (docs/experiments.md, "What resume
guarantees"). Nothing loaded from disk runs code.
"""

from __future__ import annotations

import csv
import dataclasses
import io
import json
import subprocess
import time
import warnings
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import hydra
import torch
from hydra.core.hydra_config import HydraConfig
from omegaconf import OmegaConf

from torchrl_automaton._atomic import torch_save_atomic, write_atomic
from torchrl_automaton.automata import DFA, rpni
from torchrl_automaton.data import BehaviourConfig, OfflineDataset, collect_dataset
from torchrl_automaton.envs import make_env
from torchrl_automaton.labelled_env import ground_truth_dfa
from torchrl_automaton.objectives import (
    AutomatonQ,
    DistillationDDPGLoss,
    DistillationDQNLoss,
    DistillationTD3Loss,
    fit_actor_prior,
    fit_critic_prior,
    fit_q_prior,
    init_table_from_automaton_q,
    lift_teacher_table,
    planned_experience,
    teacher_state_values,
    value_iteration,
)
from torchrl_automaton.pipeline import RunDirectory, RunRecord, differences, digest, provenance
from torchrl_automaton.pipeline.config import STAGES, Config, check, run_identity, same_run, sample_rho
from torchrl_automaton.pipeline.restart import exits_kept, resume_on_restart
from torchrl_automaton.surrogate import SurrogateEnv, build_surrogate, source_role, success_probability
from torchrl_automaton.trainers import (
    TeacherFile,
    build_agent,
    evaluate,
    find_automaton_transform,
    find_product_reward,
    make_agent_env,
    train,
)
from torchrl_automaton.trainers.curves import plot_runs
from torchrl_automaton.transforms import PotentialAdvice

# The planned teacher's experience runs this many surrogate episodes side by side: 20k frames in
# 79 batched steps (16 rows took 3 s of TorchRL step overhead), ~2 episodes per row at the
# surrogates' time limits.
PLANNED_EXPERIENCE_ROWS = 256
# summary["dfa"]["equivalent_to_truth"] in words; None: the env has no ground-truth DFA
VERDICTS = {True: "equivalent to the true one", False: "different from the true one", None: "no true one to compare"}
DISTILLATION_LOSSES = {"qlearning": DistillationDQNLoss, "dqn": DistillationDQNLoss,
                       "ddpg": DistillationDDPGLoss, "td3": DistillationTD3Loss}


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
    hydra_cfg = HydraConfig.get()
    return run_pipeline(cfg, Path(hydra_cfg.runtime.output_dir), env_group=hydra_cfg.runtime.choices.get("env"),
                        overrides=list(hydra_cfg.overrides.task))


def run_pipeline(cfg: Config, out: Path, env_group: str | None = None, overrides: Sequence[str] = ()) -> dict:
    """Validate ``cfg`` whole, take the run directory ``out`` (one process at a time) and run the
    stages; returns the summary."""
    check(cfg, env_group, overrides)
    cfg.resume = resume_on_restart(cfg.resume, out)  # a restarted SLURM job continues its run
    with RunDirectory(out), exits_kept():  # submitit's exit after a timeout requeue stays an exit
        return run_stages(cfg, out)


def load_dfa(path: str | Path, env) -> DFA:
    """A DFA file for ``env``: its symbols matched to the env's by name, and a task automaton."""
    try:
        return DFA.load(path).relabel(env.alphabet).check_task(f"DFA file {str(path)!r}")
    except ValueError as err:
        raise ValueError(f"dfa_path={str(path)!r}: {err}") from err


def run_stages(cfg: Config, out: Path) -> dict:
    checkpoint = out / "student_checkpoint.pt"
    seconds: dict[str, float] = {}
    summary: dict[str, Any] = {"config": OmegaConf.to_container(cfg, resolve=True)}
    for key in ("dataset_path", "dfa_path", "teacher_path", "resume", "progress", "checkpoint_every", "logger"):
        summary["config"].pop(key)  # where artifacts come from and how runs are logged change no number
    summary["config"].pop("skip_done")
    inputs = {}
    for key in ("dataset_path", "dfa_path", "teacher_path"):
        path = getattr(cfg, key)
        if path is not None:
            if not Path(path).exists():
                raise ValueError(f"{key}={path!r} does not exist")
            inputs[key] = provenance(path)
    if inputs:  # a run built from reused artifacts says so, with their content hashes
        summary["inputs"] = inputs
    if cfg.skip_done and (out / "summary.json").exists():
        done = json.loads((out / "summary.json").read_text())
        # The defaults as JSON would store them; OmegaConf.structured(Config) cannot resolve this
        # module's annotations inside a joblib worker, where the script is not __main__.
        defaults = json.loads(json.dumps(dataclasses.asdict(Config())))
        if (same_run(run_identity(done.get("config")), run_identity(summary["config"]), run_identity(defaults))
                and done.get("inputs", {}) == inputs):
            print(f"skip_done: {out} already holds this configuration's summary.json")
            return done

    # What this run is: every stage's config (stop_after aside: a resumed run may go further) and
    # its inputs. Resume continues only that run, and reuses only the artifacts it wrote.
    identity = {"config": run_identity({k: v for k, v in summary["config"].items() if k != "stop_after"}),
                "inputs": inputs}
    record_path, reuse = out / "run.json", set()
    if cfg.resume and record_path.exists():
        record = RunRecord.load(record_path)
        changed = differences(record.identity, identity)
        if changed:
            raise ValueError(f"cannot resume {out}: the configuration differs from the interrupted run's "
                             f"({'; '.join(changed)})")
        reuse = {name for name in ("dataset", "dfa.json", "teacher.pt") if record.verified(out, name)}
    elif cfg.resume and any((out / name).exists() for name in ("dataset", "dfa.json", "teacher.pt", checkpoint.name)):
        raise ValueError(f"cannot resume {out}: it holds artifacts but no run.json, so nothing says which run wrote "
                         "them; start afresh without resume=true")
    else:
        record = RunRecord(identity)
        record.save(record_path)

    def wrote(name: str) -> None:
        record.artifacts[name] = digest(out / name)
        record.save(record_path)

    summary["code"] = code_version()
    env_kwargs = {} if cfg.env.time_limit is None else {"time_limit": cfg.env.time_limit}
    # the product reward's coefficients, the same for the teacher in the surrogate and the student
    product_reward = {"step_cost": cfg.env.step_cost, "shaping": cfg.env.shaping,
                      "shaping_scale": cfg.env.shaping_scale}
    reference = make_env(cfg.env.name, **env_kwargs)  # one row: the true DFA, dataset checks, observations
    truth = ground_truth_dfa(reference)  # None: a user env without task_dfa()
    # Every artifact the run was given is read and checked before the first stage.
    given_dataset = OfflineDataset.load(cfg.dataset_path, env=reference) if cfg.dataset_path is not None else None
    given_dfa = load_dfa(cfg.dfa_path, reference) if cfg.dfa_path is not None else None
    given_teacher = TeacherFile.load(cfg.teacher_path) if cfg.teacher_path is not None else None
    if given_teacher is not None and given_teacher.dfa.alphabet != reference.alphabet:
        raise ValueError(f"teacher_path={cfg.teacher_path!r} was trained over the symbols "
                         f"{given_teacher.dfa.alphabet}, but {cfg.env.name!r} labels steps with {reference.alphabet}")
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
        if given_dataset is not None:
            dataset = given_dataset
        elif "dataset" in reuse:
            dataset = OfflineDataset.load(out / "dataset", env=reference)
        else:
            dataset = collect_dataset(cfg.env.name, "student", cfg.dataset.episodes, batch_size=cfg.dataset.batch_size,
                                      behaviour=behaviour, seed=cfg.seed, path=out / "dataset", **env_kwargs)
            wrote("dataset")
        data_summary = dataset.summary()
        write_json(out / "dataset_summary.json", data_summary.to_dict())
        summary["dataset"] = data_summary.to_dict()
        seconds["collect"] = time.perf_counter() - start
        print(f"[collect] {data_summary}".replace("\n", "\n          "))

    # 2. the task automaton
    dfa = truth  # replaced by the learned DFA unless dfa_source=ground_truth
    if "rpni" in stages:
        start = time.perf_counter()
        if given_dfa is not None:
            learned = given_dfa
        elif "dfa.json" in reuse:
            learned = load_dfa(out / "dfa.json", reference)
        else:
            learned = rpni(dataset.traces(collapse_repeats=cfg.collapse_repeats), alphabet_size=len(dataset.alphabet),
                           alphabet=dataset.alphabet)
        learned.save(out / "dfa.json")
        wrote("dfa.json")
        (out / "dfa.dot").write_text(learned.to_dot())
        learned.draw(out / "dfa.png")
        counterexample = None if truth is None else learned.equivalent(truth)
        summary["dfa"] = {"states": learned.num_states, "true_states": None if truth is None else truth.num_states,
                          "equivalent_to_truth": None if truth is None else counterexample is None,
                          "counterexample": counterexample}
        seconds["rpni"] = time.perf_counter() - start
        if truth is None:
            print(f"[rpni] {learned.num_states} states (the env has no ground-truth DFA to compare with)")
        else:
            verdict = "equivalent to the ground truth" if counterexample is None else \
                f"differs from the ground truth on {[learned.alphabet[a] for a in counterexample]}"
            print(f"[rpni] {learned.num_states} states ({truth.num_states} in the true task DFA), {verdict}")
        if cfg.dfa_source == "learned":
            dfa = learned
    reused_teacher = given_teacher if given_teacher is not None else (
        TeacherFile.load(out / "teacher.pt") if "teacher.pt" in reuse else None)
    if "teacher" in stages and reused_teacher is not None and reused_teacher.dfa != dfa:
        raise ValueError(f"{cfg.teacher_path or out / 'teacher.pt'} was trained with another automaton "
                         f"({reused_teacher.dfa}) than this run's ({dfa})")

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
    automaton_q = teacher = None
    if "teacher" in stages:
        start = time.perf_counter()
        if reused_teacher is not None:
            teacher = reused_teacher
            if tuple(teacher.table.shape[::2]) != (model.num_states, model.num_actions):
                raise ValueError(f"{cfg.teacher_path or out / 'teacher.pt'} holds a table over "
                                 f"{teacher.table.shape[0]} states × {teacher.table.shape[2]} actions, but this run's "
                                 f"surrogate has {model.num_states} × {model.num_actions}")
        else:
            teacher_cfg = dataclasses.replace(OmegaConf.to_object(cfg.teacher), baseline="no_distill", seed=cfg.seed,
                                              progress=cfg.progress)

            def teacher_env(batch_size: int, seed: int):
                env = SurrogateEnv(model, time_limit=teacher_time_limit, batch_size=[batch_size], seed=seed)
                return make_agent_env(env, teacher_cfg, dfa, **product_reward)

            if cfg.teacher_method == "planning":
                # The surrogate is a known MDP: solve it, then roll the solution out ε-greedily
                # for the experience AutomatonQ averages over.
                env = teacher_env(teacher_cfg.num_envs, teacher_cfg.seed)
                agent = build_agent(env, teacher_cfg)
                with torch.no_grad():
                    agent.policy[0].module.table.copy_(
                        value_iteration(model, find_automaton_transform(env), find_product_reward(env),
                                        teacher_cfg.gamma))
                experience = planned_experience(teacher_env(PLANNED_EXPERIENCE_ROWS, teacher_cfg.seed),
                                                agent.policy[0].module.table.detach(), teacher_cfg.total_frames,
                                                teacher_cfg.eps_end, teacher_cfg.seed)
                metrics = [{"frames": 0, "grad_steps": 0, **evaluate(
                    teacher_env(teacher_cfg.eval_episodes, teacher_cfg.seed + 1), agent.policy, reward_key="reward")}]
            else:
                trained = train(teacher_env, teacher_cfg, eval_reward_key="reward",
                                logger=make_logger(cfg.logger, out, "teacher"), description="teacher")
                agent, experience, metrics = trained.agent, trained.replay_buffer[:], trained.metrics
            table = agent.policy[0].module.table.detach().clone()
            # Exact, not from a few greedy episodes: the surrogate is a known MDP.
            start_law = model.start_distribution()
            success = {
                "exact": float(start_law @ success_probability(model, dfa, teacher_time_limit, table.argmax(-1))[:, 0]),
                "optimal": float(start_law @ success_probability(model, dfa, teacher_time_limit)[:, 0])}
            teacher = TeacherFile(
                table=table, dfa=dfa, metrics=metrics, success=success, loss=agent.loss.state_dict(),
                automaton_q=AutomatonQ.from_experience(experience, agent.policy[0], dfa.num_states, dfa.alphabet_size,
                                                       alphabet=dfa.alphabet),
                config={"method": cfg.teacher_method, **dataclasses.asdict(teacher_cfg)})
            teacher.save(out / "teacher.pt")
            wrote("teacher.pt")
        automaton_q = teacher.automaton_q
        automaton_q.save(out / "automaton_q.pt")
        (out / "automaton_q.txt").write_text(automaton_q.to_table(dfa.alphabet) + "\n")
        write_csv(out / "teacher_metrics.csv", teacher.metrics)
        if len(teacher.metrics) > 1:  # a planned teacher has one evaluation: no curve to draw
            plot_runs({"teacher": teacher.metrics}, out / "teacher_curves.png",
                      f"teacher in the {cfg.env.name} surrogate")
        summary["teacher"] = curve_figures(teacher.metrics)
        exact = ""
        if teacher.success is not None:
            summary["teacher"]["success_exact"] = round(teacher.success["exact"], 4)
            summary["teacher"]["success_optimal"] = round(teacher.success["optimal"], 4)
            exact = f" (exactly {teacher.success['exact']:.1%}; the surrogate allows {teacher.success['optimal']:.1%})"
            gap = teacher.success["optimal"] - teacher.success["exact"]
            if gap > cfg.teacher_gap_warning:
                warnings.warn(f"the teacher's greedy success in the surrogate, {teacher.success['exact']:.1%}, is "
                              f"{gap:.1%} below the surrogate's optimum {teacher.success['optimal']:.1%} (more than "
                              f"teacher_gap_warning={cfg.teacher_gap_warning}): distillation can only pass on what "
                              "the teacher knows", stacklevel=1)
        seconds["teacher"] = time.perf_counter() - start
        print(f"[teacher] greedy success in the surrogate {teacher.metrics[-1]['success_rate']:.0%}{exact}\n"
              f"{automaton_q}")

    # 5. the student in the real env
    if "student" in stages:
        start = time.perf_counter()
        paper = cfg.distill and cfg.transfer == "paper"
        trainer_baseline = {"automaton": "distill" if paper else "no_distill"}.get(cfg.baseline, cfg.baseline)
        # A teacher_env surrogate's states are another map's cells: no φ_s to fit a DQN prior through.
        liftable = cfg.algo.algo != "dqn" or source_role(cfg.env.surrogate_source) == "student"
        lifted = cfg.distill and cfg.transfer == "lifted"
        prior = lifted or (paper and cfg.distill_init and liftable)
        # A student that starts from the teacher's values may explore less (transfer_epsilon).
        exploration = {"eps_init": cfg.transfer_epsilon} if prior and cfg.transfer_epsilon is not None else {}
        student_cfg = dataclasses.replace(OmegaConf.to_object(cfg.algo), baseline=trainer_baseline, seed=cfg.seed,
                                          progress=cfg.progress, **exploration)
        advice = None
        if cfg.distill and cfg.transfer == "advice":
            advice = PotentialAdvice(teacher_state_values(teacher.table), student_cfg.gamma,
                                     model.state_abstraction())
            summary["advice"] = {"potential_min": round(float(advice.potential.min()), 6),
                                 "potential_max": round(float(advice.potential.max()), 6)}

        def student_env(batch_size: int, seed: int):
            # Only the training rows start anywhere; evaluation (seed + 1) starts at the map's start.
            start_anywhere = {"random_start": True} if cfg.env.random_start and seed == student_cfg.seed else {}
            base = make_env(cfg.env.name, batch_size=[batch_size], seed=seed, **env_kwargs, **start_anywhere)
            if not automaton_method:
                return make_agent_env(base, student_cfg)
            if cfg.student_reward == "env":  # the paper's student: the env's own reward, ω in the state
                return make_agent_env(base, student_cfg, dfa, product_reward=False)
            return make_agent_env(base, student_cfg, dfa, advice=None if advice is None else advice.clone(),
                                  **product_reward)

        loss_cls, loss_kwargs = None, None
        if paper:
            loss_cls = DISTILLATION_LOSSES[student_cfg.algo]
            loss_kwargs = {"automaton_q": automaton_q,
                           "rho": sample_rho(cfg.distill_rho, cfg.distill_rho_per, student_cfg)}
        torch.manual_seed(student_cfg.seed)
        env = student_env(student_cfg.num_envs, student_cfg.seed)
        agent = build_agent(env, student_cfg, loss_cls=loss_cls, loss_kwargs=loss_kwargs)
        if lifted and student_cfg.algo == "qlearning":
            # The teacher's table through φ_s: Q[s, ω, a] = Q_T[φ_s(s), ω, a].
            lift_teacher_table(agent.policy[0].module, teacher.table, model.state_abstraction())
        elif paper and cfg.distill_init and student_cfg.algo == "qlearning":
            # Paper §4.3: the student's Q-table starts from the teacher's automaton-level values.
            init_table_from_automaton_q(agent.policy[0].module, automaton_q)
        elif prior and student_cfg.algo != "qlearning":
            # The network students start from the teacher's table lifted through φ_s (and φ_a): a DQN
            # network fitted to it, an actor-critic's critic fitted to it and its actor greedy on that.
            # A teacher_env surrogate's states are another map's cells, with no φ_s to lift through
            # (ddpg/td3 refuse it up front; a DQN student then starts from its initialisation).
            positions = dataset.steps["position"]
            observation, cells = reference.dynamics.observe(positions), model.state_abstraction()(positions)
            if student_cfg.algo == "dqn":
                mse = fit_q_prior(agent.loss, observation, cells, teacher.table,
                                  action_abstraction=model.action_abstraction(), seed=cfg.seed)
                summary["q_prior"] = {"mse": round(mse, 6), "states": positions.shape[0]}
                print(f"[student] Q-network prior fitted to the teacher's lifted table (MSE {mse:.2g})")
            else:
                mse = fit_critic_prior(agent.loss, observation, cells, teacher.table, env.action_spec_unbatched,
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
        label = f"{student_cfg.algo} {cfg.baseline}" + (f" + {cfg.transfer} transfer" if cfg.distill else "")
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
                     f"({VERDICTS[summary['dfa']['equivalent_to_truth']]})")
    if "teacher" in summary:
        parts.append(f"a teacher at {summary['teacher']['success_rate']:.0%} success in the surrogate")
    if "student" in summary:
        student = summary["student"]
        reached = (f"first reached 90% at {student['frames_to_90']:,} frames" if student["frames_to_90"] is not None
                   else "never reached 90%")
        method = cfg.baseline + (f" + {cfg.transfer} transfer" if cfg.distill else "")
        parts.append(f"a {cfg.algo.algo} student ({method}) at {student['success_rate']:.0%} greedy success after "
                     f"{student['frames']:,} frames ({reached}; {student['steps_per_episode']:.1f} steps per episode)")
    written = sorted(p.name + ("/" if p.is_dir() else "") for p in out.iterdir() if not p.name.startswith("."))
    timing = ", ".join(f"{k} {v:.0f} s" for k, v in seconds.items())
    return (f"{cfg.env.name}, seed {cfg.seed}: " + "; ".join(parts) + f". Took {sum(seconds.values()):.0f} s "
            f"({timing}). Wrote {out}: {', '.join(written)}.")


if __name__ == "__main__":
    main()
