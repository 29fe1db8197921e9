"""``run(cfg, out)``: the whole method in one run directory (DESIGN.md, "The pipeline").

The config is validated whole before the first stage; the run holds ``out`` alone (``.lock``)
and records what it is in ``run.json``, which resume checks; the :mod:`planner` says which
stages run and which artifacts are read instead; each stage
(:mod:`torchrl_automaton.pipeline.stages`) writes its artifact into ``out``; ``summary.json``
and ``timings.json`` close the run. Nothing loaded from disk runs code.
"""

from __future__ import annotations

import contextlib
import dataclasses
import json
import subprocess
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from omegaconf import OmegaConf

import torchrl_automaton
from torchrl_automaton.automata import DFA
from torchrl_automaton.data import OfflineDataset
from torchrl_automaton.envs import make_env
from torchrl_automaton.labelled_env import ground_truth_dfa
from torchrl_automaton.pipeline import stages as stage
from torchrl_automaton.pipeline.artifacts import Summary, curve_figures, write_csv, write_json
from torchrl_automaton.pipeline.config import Config, check, run_identity, same_run
from torchrl_automaton.pipeline.planner import ARTIFACTS, plan
from torchrl_automaton.pipeline.restart import exits_kept, resume_on_restart
from torchrl_automaton.pipeline.run_dir import RunDirectory, RunRecord, differences, digest, provenance
from torchrl_automaton.trainers import QLearningConfig, TeacherFile, algorithm
from torchrl_automaton.trainers.curves import plot_runs

__all__ = ["code_version", "load_dfa", "make_logger", "report_paragraph", "run", "run_seeds", "seed_dir"]

# summary["dfa"]["equivalent_to_truth"] in words; None: the env has no ground-truth DFA
VERDICTS = {True: "equivalent to the true one", False: "different from the true one", None: "no true one to compare"}
# where artifacts come from and how runs are logged change no number: not in summary["config"]
UNRECORDED = ("dataset_path", "dfa_path", "teacher_path", "resume", "progress", "checkpoint_every", "logger",
              "skip_done", "seeds")
CHECKPOINT = "student_checkpoint.pt"


def code_version(root: Path = Path(torchrl_automaton.__file__).resolve().parent.parent) -> dict[str, Any]:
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


def make_logger(kind: str, out: Path, name: str):
    """The torchrl logger ``logger=`` names (``csv``, ``tensorboard``), writing under ``out/logs``."""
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


def load_dfa(path: str | Path, env) -> DFA:
    """A DFA file for ``env``: its symbols matched to the env's by name, and a task automaton."""
    try:
        return DFA.load(path).relabel(env.alphabet).check_task(f"DFA file {str(path)!r}")
    except ValueError as err:
        raise ValueError(f"dfa_path={str(path)!r}: {err}") from err


def schema_defaults(cfg: Config) -> dict[str, Any]:
    """The schema's defaults for ``cfg``'s run: its algorithm's node (``Config``'s ``algo`` is
    the shared fields alone) and the teacher's."""
    return {**dataclasses.asdict(Config()), "algo": dataclasses.asdict(algorithm(cfg.algo.algo).config()),
            "teacher": dataclasses.asdict(QLearningConfig())}


def run(cfg: Config, out: str | Path, env_group: str | None = None, overrides: Sequence[str] = ()) -> Summary:
    """Validate ``cfg`` whole, take the run directory ``out`` (one process at a time) and run the
    stages; returns the summary. ``env_group`` and ``overrides``: Hydra's ``env=`` choice and the
    command line's overrides, which the validation checks where a caller knows them."""
    out = Path(out)
    check(cfg, env_group, overrides)
    if cfg.seeds is not None:
        raise ValueError(f"seeds={list(cfg.seeds)} runs several seeds: call run_seeds")
    cfg.resume = resume_on_restart(cfg.resume, out)  # a restarted SLURM job continues its run
    with RunDirectory(out), exits_kept():  # submitit's exit after a timeout requeue stays an exit
        stages = _stages(cfg, out)
        try:
            request = next(stages)
        except StopIteration as finished:  # skip_done, or stop_after before the student
            return finished.value
        ((_, outcome),) = stage.students([request])
        return _finish(stages, outcome)


def _finish(stages, outcome) -> Summary:
    """Send a run's student ``outcome`` into its stages and return its summary."""
    try:
        stages.send(outcome)
    except StopIteration as finished:
        return finished.value
    raise RuntimeError("the run's stages asked for a second student")  # pragma: no cover


def seed_dir(out: str | Path, seed: int) -> Path:
    """Where :func:`run_seeds` writes seed ``seed``'s run under ``out``: ``out/seed<seed>``."""
    return Path(out) / f"seed{seed}"


def run_seeds(cfg: Config, out: str | Path, env_group: str | None = None,
              overrides: Sequence[str] = ()) -> list[Summary]:
    """:func:`run` for each seed of ``cfg.seeds``, in one process, into :func:`seed_dir`
    ``(out, seed)``: every seed's stages up to the teacher run in turn, then the students of the
    seeds that learned one DFA train as one seed batch where they can
    (:func:`~torchrl_automaton.pipeline.stages.students`: a tabular student, no per-seed reward),
    the others one after the other.
    Each run directory is then what ``run`` with ``seed=<seed>`` writes (its ``summary.json``
    identical; a batched student keeps no checkpoint). Returns the summaries in seed order."""
    out = Path(out)
    check(cfg, env_group, overrides)
    if cfg.seeds is None:
        raise ValueError("run_seeds needs cfg.seeds, a list of seeds")
    configs = []
    for seed in cfg.seeds:
        one = cfg.copy()
        one.seed, one.seeds = int(seed), None
        one.resume = resume_on_restart(cfg.resume, seed_dir(out, seed))
        configs.append(one)
    with contextlib.ExitStack() as held, exits_kept():
        for one in configs:
            held.enter_context(RunDirectory(seed_dir(out, one.seed)))
        runs = [_stages(one, seed_dir(out, one.seed)) for one in configs]
        summaries: list[Summary | None] = [None] * len(runs)
        failed: dict[int, BaseException] = {}
        waiting = {}
        for i, stages in enumerate(runs):
            try:
                waiting[i] = next(stages)
            except StopIteration as finished:
                summaries[i] = finished.value
            except Exception as err:  # one seed's failure stops that seed, not the others
                failed[configs[i].seed] = err
        # Each group of students is written as soon as it has trained.
        indices = list(waiting)
        for j, outcome in stage.students(list(waiting.values())) if waiting else ():
            summaries[indices[j]] = _finish(runs[indices[j]], outcome)
    if failed:
        seed, err = next(iter(failed.items()))
        raise RuntimeError(f"seeds {sorted(failed)} failed before their students (the others finished); "
                           f"seed {seed}: {err}") from err
    return summaries


def _stages(cfg: Config, out: Path):
    """The stages of one run in ``out``, as a generator: it yields the student stage's
    :class:`~torchrl_automaton.pipeline.stages.StudentRequest` and is sent back ``(Student,
    seconds, batch)`` (``batch``: the seed batch's size, ``None`` when the student trained
    alone); the summary is its return value."""
    seconds: dict[str, float] = {}
    summary = Summary(config=OmegaConf.to_container(cfg, resolve=True))
    for key in UNRECORDED:
        summary["config"].pop(key)
    inputs = {}
    for key in ARTIFACTS.values():
        path = getattr(cfg, key)
        if path is not None:
            if not Path(path).exists():
                raise ValueError(f"{key}={path!r} does not exist")
            inputs[key] = provenance(path)
    if inputs:  # a run built from reused artifacts says so, with their content hashes
        summary["inputs"] = inputs
    if cfg.skip_done and (out / "summary.json").exists():
        done = Summary.load(out / "summary.json")
        defaults = json.loads(json.dumps(schema_defaults(cfg)))  # as JSON would store them
        if (same_run(run_identity(done.get("config")), run_identity(summary["config"]), run_identity(defaults))
                and done.get("inputs", {}) == inputs):
            print(f"skip_done: {out} already holds this configuration's summary.json")
            return done

    # What this run is: every stage's config (stop_after aside: a resumed run may go further) and
    # its inputs. Resume continues only that run, and reuses only the artifacts it wrote.
    identity = {"config": run_identity({k: v for k, v in summary["config"].items() if k != "stop_after"}),
                "inputs": inputs}
    record_path, resumable = out / "run.json", set()
    if cfg.resume and record_path.exists():
        record = RunRecord.load(record_path)
        # a run.json written before the reward and per-algorithm nodes: read in today's layout
        stored = {**record.identity, "config": run_identity(record.identity.get("config"))}
        changed = differences(stored, identity)
        if changed:
            raise ValueError(f"cannot resume {out}: the configuration differs from the interrupted run's "
                             f"({'; '.join(changed)})")
        resumable = {name for name in ARTIFACTS if record.verified(out, name)}
    elif cfg.resume and any((out / name).exists() for name in (*ARTIFACTS, CHECKPOINT)):
        raise ValueError(f"cannot resume {out}: it holds artifacts but no run.json, so nothing says which run wrote "
                         "them; start afresh without resume=true")
    else:
        record = RunRecord(identity)
        record.save(record_path)

    def wrote(name: str) -> None:
        record.artifacts[name] = digest(out / name)
        record.save(record_path)

    summary["code"] = code_version()
    reference = make_env(cfg.env.name, **stage.env_kwargs(cfg))  # one row: the true DFA, dataset checks
    truth = ground_truth_dfa(reference)  # None: a user env without task_dfa()
    the_plan = plan(cfg, out, resumable)
    # Every artifact the run is given is read and checked before the first stage.
    reused = the_plan.reused
    given_dataset = OfflineDataset.load(reused["dataset"], env=reference) if "dataset" in reused else None
    given_dfa = load_dfa(reused["dfa.json"], reference) if "dfa.json" in reused else None
    given_teacher = TeacherFile.load(reused["teacher.pt"]) if "teacher.pt" in reused else None
    if given_teacher is not None and given_teacher.dfa.alphabet != reference.alphabet:
        where = f"teacher_path={cfg.teacher_path!r}" if cfg.teacher_path is not None else str(reused["teacher.pt"])
        raise ValueError(f"{where} was trained over the symbols "
                         f"{given_teacher.dfa.alphabet}, but {cfg.env.name!r} labels steps with {reference.alphabet}")

    # 1. offline data from the student env
    dataset = None
    if "collect" in the_plan.stages:
        start = time.perf_counter()
        dataset = given_dataset
        if dataset is None:
            dataset = stage.collect(cfg, path=out / "dataset")
            wrote("dataset")
        data_summary = dataset.summary()
        write_json(out / "dataset_summary.json", data_summary.to_dict())
        summary["dataset"] = data_summary.to_dict()
        seconds["collect"] = time.perf_counter() - start
        print(f"[collect] {data_summary}".replace("\n", "\n          "))

    # 2. the task automaton
    dfa = truth  # replaced by the learned DFA unless dfa_source=ground_truth
    if "rpni" in the_plan.stages:
        start = time.perf_counter()
        learned = given_dfa if given_dfa is not None else stage.learn_automaton(cfg, dataset)
        learned.save(out / "dfa.json")
        wrote("dfa.json")
        (out / "dfa.dot").write_text(learned.to_dot())
        learned.draw(out / "dfa.png")
        counterexample = None if truth is None else learned.equivalent(truth)
        how = "dfa_path" if given_dfa is not None else cfg.automaton.learner
        summary["dfa"] = {"states": learned.num_states, "true_states": None if truth is None else truth.num_states,
                          "equivalent_to_truth": None if truth is None else counterexample is None,
                          "counterexample": counterexample}
        seconds["rpni"] = time.perf_counter() - start
        if truth is None:
            print(f"[rpni] {how}: {learned.num_states} states (the env has no ground-truth DFA to "
                  "compare with)")
        else:
            verdict = "equivalent to the ground truth" if counterexample is None else \
                f"differs from the ground truth on {[learned.alphabet[a] for a in counterexample]}"
            print(f"[rpni] {how}: {learned.num_states} states ({truth.num_states} in the true task "
                  f"DFA), {verdict}")
        if cfg.dfa_source == "learned":
            dfa = learned
    if "teacher" in the_plan.stages and given_teacher is not None and given_teacher.dfa != dfa:
        raise ValueError(f"{reused['teacher.pt']} was trained with another automaton ({given_teacher.dfa}) than "
                         f"this run's ({dfa})")

    # 3. the surrogate teacher MDP
    surrogate = None
    if "surrogate" in the_plan.stages:
        start = time.perf_counter()
        surrogate = stage.surrogate(cfg, dataset)
        surrogate.save(out / "surrogate_model.pt")
        counted = summary["surrogate"] = surrogate.summary()
        seconds["surrogate"] = time.perf_counter() - start
        print(f"[surrogate] {counted['source']}: {counted['states']} abstract states × {counted['actions']} actions, "
              f"{counted['transitions']:,} transitions counted")

    # 4. the teacher in surrogate ⊗ DFA, and its automaton-level Q table
    teacher = None
    if "teacher" in the_plan.stages:
        start = time.perf_counter()
        teacher = given_teacher
        if teacher is not None:
            model = surrogate.model
            if tuple(teacher.table.shape[::2]) != (model.num_states, model.num_actions):
                raise ValueError(f"{reused['teacher.pt']} holds a table over {teacher.table.shape[0]} states × "
                                 f"{teacher.table.shape[2]} actions, but this run's surrogate has "
                                 f"{model.num_states} × {model.num_actions}")
        else:
            learned = cfg.teacher_method == "qlearning"  # a planned teacher logs nothing
            teacher = stage.teacher(cfg, surrogate, dfa, logger=make_logger(cfg.logger, out, "teacher") if learned
                                    else None)
            teacher.save(out / "teacher.pt")
            wrote("teacher.pt")
        teacher.automaton_q.save(out / "automaton_q.pt")
        (out / "automaton_q.txt").write_text(teacher.automaton_q.to_table(dfa.alphabet) + "\n")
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
            stage.warn_teacher_gap(cfg, teacher.success)  # a reused teacher too
        seconds["teacher"] = time.perf_counter() - start
        print(f"[teacher] greedy success in the surrogate {teacher.metrics[-1]['success_rate']:.0%}{exact}\n"
              f"{teacher.automaton_q}")

    # 5. the student in the real env
    if "student" in the_plan.stages:
        student, seconds["student"], batch = yield stage.StudentRequest(
            cfg, dfa, teacher=teacher, surrogate=surrogate, dataset=dataset,
            logger=make_logger(cfg.logger, out, "student"), checkpoint_path=out / CHECKPOINT, resume=cfg.resume)
        summary.update(student.figures)
        student.save(out)
        label = f"{cfg.algo.algo} {cfg.baseline}" + (f" + {cfg.transfer} transfer" if cfg.distill else "")
        plot_runs({label: student.metrics}, out / "curves.png", f"{cfg.env.name}: student")
        summary["student"] = curve_figures(student.metrics)
        final = student.metrics[-1]
        print(f"[student] {final['success_rate']:.0%} greedy success after {int(final['frames']):,} frames, "
              f"{final['steps_per_episode']:.1f} steps per episode")

    summary.save(out / "summary.json")
    # A batched student's seconds are its share of the batch's, which timings.json names.
    batched = {"student_seed_batch": batch} if "student" in the_plan.stages and batch is not None else {}
    write_json(out / "timings.json", {**{k: round(v, 3) for k, v in seconds.items()}, **batched})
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
