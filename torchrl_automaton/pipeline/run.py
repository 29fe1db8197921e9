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
import hashlib
import json
import subprocess
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from omegaconf import OmegaConf

import torchrl_automaton
from torchrl_automaton._atomic import write_atomic
from torchrl_automaton.envs import make_env
from torchrl_automaton.envs.feasible import feasible_difference
from torchrl_automaton.labelled_env import ground_truth_dfa
from torchrl_automaton.pipeline import stages as stage
from torchrl_automaton.pipeline.artifacts import Summary, curve_figures, write_csv, write_json
from torchrl_automaton.pipeline.config import Config, check, run_identity, same_run
from torchrl_automaton.pipeline.inputs import check_teacher_dfa, load_dataset, load_dfa, load_teacher, source_name
from torchrl_automaton.pipeline.planner import ARTIFACTS, plan
from torchrl_automaton.pipeline.restart import exits_kept, hold_after_checkpoint, resume_on_restart
from torchrl_automaton.pipeline.run_dir import (
    RunDirectory,
    RunRecord,
    differences,
    digest,
    provenance,
    remove_artifacts,
)
from torchrl_automaton.pipeline.surrogate_data import source_role
from torchrl_automaton.trainers import QLearningConfig, algorithm
from torchrl_automaton.trainers.curves import plot_runs

__all__ = ["code_version", "env_frames", "make_logger", "report_paragraph", "run", "run_seeds", "seed_dir"]

# summary["dfa"]["equivalent_to_truth"] in words; None: the env has no ground-truth DFA
VERDICTS = {True: "equivalent to the true one", False: "different from the true one", None: "no true one to compare"}
# where artifacts come from and how runs are logged change no number: not in summary["config"]
UNRECORDED = ("dataset_path", "dfa_path", "teacher_path", "resume", "overwrite", "progress", "checkpoint_every",
              "logger", "skip_done", "seeds")
CHECKPOINT = "student_checkpoint.pt"
# Every file and folder a run writes into its directory besides run.json and .lock: what a fresh
# run removes (Hydra's .hydra/ and train.log are Hydra's, and anything else is the user's).
RUN_FILES = ("dataset", "dataset_summary.json", "dfa.json", "dfa.dot", "dfa.png", "surrogate_model.pt", "teacher.pt",
             "teacher_metrics.csv", "teacher_curves.png", "automaton_q.pt", "automaton_q.txt", "student.pt",
             "student_metrics.csv", "curves.png", CHECKPOINT, "summary.json", "timings.json", "logs")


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
    defaults = run_identity(json.loads(json.dumps(schema_defaults(cfg))))  # as JSON would store them
    if cfg.skip_done and (out / "summary.json").exists():
        # Refused rather than taken as not done: summary.json is written atomically, so a damaged
        # one was damaged by something else, and running on would replace the run's record.
        try:
            done = Summary.load(out / "summary.json")
        except ValueError as err:
            raise ValueError(f"skip_done=true cannot tell whether {out} holds this run: {err}; remove the damaged "
                             "summary.json (and rerun) or look into what wrote it") from err
        if same_run(run_identity(done.get("config")), run_identity(summary["config"]), defaults) \
                and done.get("inputs", {}) == inputs:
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
        record.verified(out, CHECKPOINT)  # the student continues only from the checkpoint this run wrote
    elif cfg.resume and any((out / name).exists() for name in RUN_FILES):
        raise ValueError(f"cannot resume {out}: it holds artifacts but no run.json, so nothing says which run wrote "
                         "them; start afresh without resume=true")
    earlier_files = []  # what an earlier run left that this fresh one removes before its first stage
    if not (cfg.resume and record_path.exists()):  # a fresh run (resume=true in an empty directory is one)
        earlier_files = _earlier_run_files(cfg, out, identity, defaults)
        record = RunRecord(identity)
    summary["code"] = code_version()
    # The code of each attempt: a resumed run made by other code than its start says so.
    if not record.code or record.code[-1] != summary["code"]:
        record.code.append(summary["code"])
    earlier = [version for version in record.code if version != summary["code"]]
    if earlier:
        summary["resumed_from_code"] = earlier

    def wrote(name: str) -> None:
        record.artifacts[name] = digest(out / name)
        record.save(record_path)

    def upstream(name: str) -> str | None:
        """The SHA-256 of the reusable artifact ``name`` (``ARTIFACTS``) this run reads, if any."""
        key = ARTIFACTS[name]
        return inputs[key]["sha256"] if key in inputs else record.artifacts.get(name)

    reference = make_env(cfg.env.name, **stage.env_kwargs(cfg))  # one row: the true DFA, dataset checks
    truth = ground_truth_dfa(reference)  # None: a user env without task_dfa()
    the_plan = plan(cfg, out, resumable)
    # Every artifact the run is given is read and checked before the first stage.
    reused = the_plan.reused
    where = {name: source_name(key, getattr(cfg, key), reused[name]) for name, key in ARTIFACTS.items()
             if name in reused}
    given_dataset = load_dataset(reused["dataset"], where["dataset"], cfg, reference) if "dataset" in reused else None
    given_dfa = load_dfa(reused["dfa.json"], where["dfa.json"], reference) if "dfa.json" in reused else None
    # This run's DFA before any stage, where it is not learned here: the teacher is checked against it now.
    known_dfa = truth if cfg.dfa_source == "ground_truth" else given_dfa
    given_teacher = (load_teacher(reused["teacher.pt"], where["teacher.pt"], cfg, reference, known_dfa)
                     if "teacher.pt" in reused else None)

    # Only now, with every given artifact read and checked, is the earlier run's work removed.
    if earlier_files:
        removed = remove_artifacts(out, earlier_files)
        print(f"a fresh run{' (overwrite=true)' * cfg.overwrite}: removed the earlier run's {', '.join(removed)} "
              f"from {out}")
    record.save(record_path)

    # 1. offline data from the student env
    dataset = None
    if "collect" in the_plan.stages:
        start = time.perf_counter()
        dataset = given_dataset
        if dataset is None:
            dataset = stage.collect(cfg, path=out / "dataset")
        if dataset is None:
            print("[collect] dataset.episodes=0: no offline data (the rounds start from the student's own episodes)")
        else:
            if given_dataset is None:
                wrote("dataset")
            data_summary = dataset.summary()
            write_json(out / "dataset_summary.json", data_summary.to_dict())
            summary["dataset"] = data_summary.to_dict()
            print(f"[collect] {data_summary}".replace("\n", "\n          "))
        seconds["collect"] = time.perf_counter() - start

    # 2. the task automaton
    dfa = truth  # replaced by the learned DFA unless dfa_source=ground_truth
    if "rpni" in the_plan.stages:
        start = time.perf_counter()
        learned = given_dfa if given_dfa is not None else stage.learn_automaton(cfg, dataset)
        learned.save(out / "dfa.json")
        wrote("dfa.json")
        write_atomic(out / "dfa.dot", learned.to_dot().encode())
        learned.draw(out / "dfa.png")
        counterexample = None if truth is None else learned.equivalent(truth)
        feasible = feasible_difference(reference, learned, truth)
        how = "dfa_path" if given_dfa is not None else cfg.automaton.learner
        summary["dfa"] = {"states": learned.num_states, "true_states": None if truth is None else truth.num_states,
                          "equivalent_to_truth": None if truth is None else counterexample is None,
                          "counterexample": counterexample, **feasible}
        seconds["rpni"] = time.perf_counter() - start
        if truth is None:
            print(f"[rpni] {how}: {learned.num_states} states (the env has no ground-truth DFA to "
                  "compare with)")
        else:
            verdict = "equivalent to the ground truth" if counterexample is None else \
                f"differs from the ground truth on {[learned.alphabet[a] for a in counterexample]}" + {
                    True: ", a sequence the env cannot produce: equivalent on every one it can",
                    False: ", which the env can produce",
                    None: " (whether the env can produce it is not known: it has no move table)",
                }[feasible["equivalent_on_feasible"]]
            print(f"[rpni] {how}: {learned.num_states} states ({truth.num_states} in the true task "
                  f"DFA), {verdict}")
        if cfg.dfa_source == "learned":
            dfa = learned
    if "teacher" in the_plan.stages and given_teacher is not None:
        check_teacher_dfa(given_teacher, dfa, where["teacher.pt"])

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
        if teacher is not None and cfg.teacher_path is None and teacher.sources.get("dataset") != upstream("dataset"):
            raise ValueError(f"{reused['teacher.pt']} was trained from another dataset than this run's (SHA-256 "
                             f"{teacher.sources.get('dataset', 'not recorded')} ≠ {upstream('dataset')}): remove it "
                             "or start the run afresh without resume=true")
        if teacher is None:
            learned = cfg.teacher_method == "qlearning"  # a planned teacher logs nothing
            teacher = stage.teacher(cfg, surrogate, dfa, logger=make_logger(cfg.logger, out, "teacher") if learned
                                    else None)
            teacher.sources = {"dataset": upstream("dataset")} if upstream("dataset") is not None else {}
            teacher.save(out / "teacher.pt")
            wrote("teacher.pt")
        teacher.automaton_q.save(out / "automaton_q.pt")
        write_atomic(out / "automaton_q.txt", (teacher.automaton_q.to_table(dfa.alphabet) + "\n").encode())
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
            logger=make_logger(cfg.logger, out, "student"), checkpoint_path=out / CHECKPOINT, resume=cfg.resume,
            # what the checkpoint was trained from: this run's identity and every input it read
            checkpoint_identity={"run": hashlib.sha256(json.dumps(identity, sort_keys=True).encode()).hexdigest(),
                                 **{name: upstream(name) for name in ARTIFACTS if upstream(name) is not None}},
            checkpoint_log=_RecordedCheckpoint(record, record_path, out / CHECKPOINT))
        summary.update(student.figures)
        student.save(out)
        label = f"{cfg.algo.algo} {cfg.baseline}" + (f" + {cfg.transfer} transfer" if cfg.distill else "")
        plot_runs({label: student.metrics}, out / "curves.png", f"{cfg.env.name}: student")
        summary["student"] = curve_figures(student.metrics)
        summary["frames"] = spent = env_frames(cfg, summary)
        reached = summary["student"]["frames_to_90"]
        summary["student"]["env_frames_to_90"] = None if reached is None else spent["before_student"] + reached
        final = student.metrics[-1]
        anywhere = ("" if "random_start_success_rate" not in final
                    else f", {final['random_start_success_rate']:.0%} from {cfg.env.eval_random_starts} random starts")
        held = summary["student"]["share_at_90_after_first"]
        held = "" if held is None else (f"; {held:.0%} of the evaluations after the first at ≥ 90% (lowest "
                                        f"{summary['student']['min_success_after_first']:.0%})")
        print(f"[student] {final['success_rate']:.0%} greedy success after {int(final['frames']):,} frames"
              f"{anywhere}, {final['steps_per_episode']:.1f} steps per episode{held}")

    summary.save(out / "summary.json")
    # A batched student's seconds are its share of the batch's, which timings.json names.
    batched = {"student_seed_batch": batch} if "student" in the_plan.stages and batch is not None else {}
    write_json(out / "timings.json", {**{k: round(v, 3) for k, v in seconds.items()}, **batched})
    print(report_paragraph(cfg, summary, seconds, out))
    return summary


def env_frames(cfg: Config, summary: dict[str, Any]) -> dict[str, int]:
    """Every env frame the run spent, by phase: the offline dataset of the student env (given
    or collected: it was paid for either way), the teacher map's episodes where the surrogate is
    built from them, the student's; ``before_student`` is the first two, what a student's
    ``frames_to_90`` adds to for ``student.env_frames_to_90``. Evaluation episodes are counted
    nowhere, for every method alike.

    Example:
        >>> from types import SimpleNamespace as NS
        >>> cfg = NS(distill=True, env=NS(surrogate_source="teacher_env"))
        >>> env_frames(cfg, {"dataset": {"steps": 700}, "surrogate": {"transitions": 300},
        ...                  "student": {"frames": 5000}})
        {'offline': 700, 'teacher_map': 300, 'student': 5000, 'before_student': 1000, 'total': 6000}
    """
    offline = summary["dataset"]["steps"] if "dataset" in summary else 0
    teacher_map = (summary["surrogate"]["transitions"] if cfg.distill and "surrogate" in summary
                   and source_role(cfg.env.surrogate_source) == "teacher" else 0)
    student = summary["student"]["frames"] if "student" in summary else 0
    return {"offline": offline, "teacher_map": teacher_map, "student": student,
            "before_student": offline + teacher_map, "total": offline + teacher_map + student}


class _RecordedCheckpoint:
    """The student checkpoint's digest in ``run.json``, in step with the file: the next digest is
    recorded before the file is replaced, with the one on disk kept as ``replacing`` until it
    is (a kill in between leaves a file that run.json names). A test may hold the run after a
    checkpoint (:func:`~torchrl_automaton.pipeline.restart.hold_after_checkpoint`)."""

    def __init__(self, record: RunRecord, record_path: Path, path: Path) -> None:
        self.record, self.record_path, self.path = record, record_path, path

    def writing(self, sha256: str) -> None:
        if self.path.exists() and CHECKPOINT in self.record.artifacts:
            self.record.replacing[CHECKPOINT] = self.record.artifacts[CHECKPOINT]
        self.record.artifacts[CHECKPOINT] = sha256
        self.record.save(self.record_path)

    def written(self, sha256: str) -> None:
        self.record.replacing.pop(CHECKPOINT, None)
        self.record.save(self.record_path)
        hold_after_checkpoint(self.path)


def _earlier_run_files(cfg: Config, out: Path, identity: dict[str, Any], defaults: dict[str, Any]) -> list[str]:
    """What an earlier run left in ``out`` (``RUN_FILES`` only), which a fresh run removes: it
    starts in an empty run directory. Refused unless ``overwrite=true`` when that was another run
    (its ``run.json`` names another configuration or other inputs, or nothing says which run)."""
    left = [name for name in RUN_FILES if (out / name).exists()]
    if not left or cfg.overwrite:
        return left
    why = "there is no run.json to say which run wrote them"
    if (out / "run.json").exists():
        earlier = RunRecord.load(out / "run.json")
        stored = {**earlier.identity, "config": run_identity(earlier.identity.get("config"))}
        if same_run(stored["config"], identity["config"], defaults) and stored.get("inputs", {}) == identity["inputs"]:
            return left  # this run again: its earlier attempt's files are replaced without asking
        why = "; ".join(differences(stored, identity)) or "run.json names another run"
    raise ValueError(f"{out} holds another run's artifacts ({', '.join(left)}; {why}): a fresh run would replace "
                     "them. Pass overwrite=true to replace them, resume=true to continue that run, or choose another "
                     "run directory")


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
        reached = (f"first reached 90% at {student['frames_to_90']:,} student frames, "
                   f"{student['env_frames_to_90']:,} env frames in all" if student["frames_to_90"] is not None
                   else "never reached 90%")
        method = cfg.baseline + (f" + {cfg.transfer} transfer" if cfg.distill else "")
        parts.append(f"a {cfg.algo.algo} student ({method}) at {student['success_rate']:.0%} greedy success after "
                     f"{student['frames']:,} frames ({reached}; {student['steps_per_episode']:.1f} steps per episode)")
    written = sorted(p.name + ("/" if p.is_dir() else "") for p in out.iterdir() if not p.name.startswith("."))
    timing = ", ".join(f"{k} {v:.0f} s" for k, v in seconds.items())
    return (f"{cfg.env.name}, seed {cfg.seed}: " + "; ".join(parts) + f". Took {sum(seconds.values()):.0f} s "
            f"({timing}). Wrote {out}: {', '.join(written)}.")
