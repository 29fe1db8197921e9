"""Aggregate ``train.py`` runs (a sweep directory) into tables and figures across seeds.

    python experiments/report.py multirun/train                      # table on stdout
    python experiments/report.py multirun/results --out docs/RESULTS_tables.md --figures docs/img/results

Statistics in the style of rliable (Agarwal et al., 2021): per (env, algo, method) the
interquartile mean (IQM) over seeds with a 95% percentile-bootstrap confidence interval
(2,000 resamples of the seeds, fixed generator seed, so the report is reproducible), of

* ``frames_to_90``: student env frames until the first greedy evaluation with ≥ 90% success.
  A run that never gets there is counted at its frame budget (a lower bound on the truth) and
  the ``reached`` column says how many runs did;
* ``final success``: the last evaluation's success rate;
* ``AUC``: the area under the success curve divided by the frames (1 = success from the start).

The aggregate over envs (per algo and method) uses the stratified bootstrap: seeds are
resampled within each env. Beside the student's frames the table gives the offline frames
(the student env's dataset and, for a ``teacher_env`` surrogate, the teacher map's), which a
fair comparison counts too, and their sum with the student's frames to 90% (per run, then
the IQM). Every run's row goes to ``runs.csv`` next to
``--out``; one figure per env and algo (``<env>_<algo>.png``) shows the IQM of each evaluation
metric with its 95% band against the student's frames, and ``<env>_<algo>_total.png`` against
every env frame (the student's plus the method's offline frames).
"""

from __future__ import annotations

import argparse
import csv
import functools
import io
import json
import sys
from collections import Counter, defaultdict
from pathlib import Path

import numpy as np
from hydra import compose, initialize_config_dir
from omegaconf import DictConfig, OmegaConf

from torchrl_automaton._atomic import write_atomic
from torchrl_automaton.pipeline import source_role
from torchrl_automaton.pipeline.artifacts import read_csv
from torchrl_automaton.pipeline.config import Config, run_identity
from torchrl_automaton.trainers.curves import ROWS, plot_bands

RESAMPLES = 2000


def iqm(values: np.ndarray, axis: int = -1) -> np.ndarray:
    """Interquartile mean: the mean of the middle 50% (25% trimmed from each end)."""
    values = np.sort(np.asarray(values, dtype=float), axis=axis)
    n = values.shape[axis]
    low, high = int(np.floor(0.25 * n)), n - int(np.floor(0.25 * n))
    return np.take(values, range(low, high), axis=axis).mean(axis=axis)


def bootstrap_ci(strata: list[np.ndarray], statistic=iqm, rng_seed: int = 0) -> tuple[float, float, float]:
    """The statistic of the pooled runs and its stratified 95% percentile-bootstrap interval.

    ``strata`` holds one array of per-seed values per task; each resample draws seeds with
    replacement within every task, then pools them.
    """
    rng = np.random.default_rng(rng_seed)
    pooled = np.concatenate(strata)
    draws = np.concatenate([s[rng.integers(0, len(s), size=(RESAMPLES, len(s)))] for s in strata], axis=1)
    stats = statistic(draws, axis=1)
    return float(statistic(pooled)), float(np.percentile(stats, 2.5)), float(np.percentile(stats, 97.5))


REWARD_DEFAULT = "/reward@_global_.reward"  # how an env yaml chooses its reward option
ENV_CONF = Path(__file__).resolve().parents[1] / "conf" / "env"


@functools.lru_cache(maxsize=None)
def train_schema():
    """The pipeline's structured config defaults, so a default is stated once (``Config``)."""
    return OmegaConf.structured(Config)


@functools.lru_cache(maxsize=None)  # one composition per env, algorithm and transfer, not per run
def todays_config(env: str | None, algo: str, transfer: str):
    """``conf/``'s composition today for an env, algorithm and transfer (settings follow the
    transfer through ``per_transfer`` and the pair through ``env_algo``, so the yaml is composed,
    not read); ``None`` for an env ``conf/`` lacks."""
    if env is None or env_yaml(env) is None:
        return None
    with initialize_config_dir(config_dir=str(ENV_CONF.parent), version_base="1.3"):
        return compose("train", overrides=[f"env={env}", f"algo={algo}", f"transfer={transfer}"])


@functools.lru_cache(maxsize=None)  # one file read per algorithm and key, not per run
def todays_algo_setting(algo: str, key: str):
    """The value an algorithm's config file sets today for ``key`` (``None``: no such file or key)."""
    path = ENV_CONF.parent / "algo" / f"{algo}.yaml"
    return OmegaConf.load(path).get(key) if path.exists() else None


@functools.lru_cache(maxsize=None)
def todays_teacher_batch() -> int | None:
    """The learned teacher's update batch conf/train.yaml sets today."""
    return OmegaConf.load(ENV_CONF.parent / "train.yaml").teacher.get("batch_size")


@functools.lru_cache(maxsize=None)
def todays_loop_setting(loop: str, key: str):
    """The value of ``key`` (a dotted path) conf/train.yaml sets today for ``loop.mode=loop``
    (its values per loop: ``${per_loop:${loop.mode},…}``)."""
    today = OmegaConf.load(ENV_CONF.parent / "train.yaml")
    today.loop.mode = loop
    return OmegaConf.select(today, key)


@functools.lru_cache(maxsize=None)  # one file read per env, not per run
def env_yaml(env: str):
    """An env's config file as written (``None``: no such file, e.g. a user env's)."""
    path = ENV_CONF / f"{env}.yaml"
    return OmegaConf.load(path) if path.exists() else None


def env_setting(env: str, key: str) -> float:
    """The value an env's config sets for ``key`` (``EnvConfig``'s default where it sets none)."""
    default = getattr(train_schema().env, key)
    return default if env_yaml(env) is None else float(env_yaml(env).get(key, default))


@functools.lru_cache(maxsize=None)
def env_reward_setting(env: str, key: str) -> float:
    """The product-reward coefficient ``key`` of the reward option an env's config chooses
    (``RewardConfig``'s default where it chooses none or the option sets none)."""
    default = getattr(train_schema().reward, key)
    defaults = [] if env_yaml(env) is None else env_yaml(env).get("defaults", [])
    choices = [entry[REWARD_DEFAULT] for entry in defaults if isinstance(entry, DictConfig) and REWARD_DEFAULT in entry]
    if not choices:
        return default
    option = OmegaConf.load(ENV_CONF.parent / "reward" / f"{choices[0]}.yaml") or {}
    return float(option.get(key, default))


def method_name(config: dict) -> str:
    """The method and any deviation from the defaults that changes it (ablations)."""
    name = config["baseline"]
    defaults = train_schema()  # for runs made before a field existed, and to tell a deviation
    # runs made before transfer existed used the paper's (the schema's default), named "distill"
    transfer = config.get("transfer", defaults.transfer) if config["distill"] else None
    if config["baseline"] == "automaton":
        name = {None: "no_distill", "paper": "distill"}.get(transfer, transfer)
    elif transfer is not None:
        name = f"{name} + {transfer}"
    variants = []
    # the tabular table's update batch where it is not today's (runs before 2026-12-20: online, batch 1)
    algo, batch = config["algo"]["algo"], config["algo"].get("batch_size")
    if algo == "qlearning" and batch is not None and batch != todays_algo_setting(algo, "batch_size"):
        variants.append("online updates" if batch == 1 else f"update batch {batch}")
    # the actor penalty's free margin where it is not today's (runs before 2026-12-21: none, u² penalized)
    if algo in ("ddpg", "td3") and config["algo"].get("actor_penalty", 0.0):
        margin = config["algo"].get("actor_penalty_margin", 0.0)
        if margin != (todays_algo_setting(algo, "actor_penalty_margin") or 0.0):
            variants.append("actor penalty on u²" if margin == 0 else f"actor penalty margin {margin:g}")
    # the actor held near its start from the teacher (algo.actor_anchor, 2026-12-22)
    anchor = config["algo"].get("actor_anchor", 0.0) if algo in ("ddpg", "td3") else 0.0
    if anchor != (todays_algo_setting(algo, "actor_anchor") or 0.0):
        over = config["algo"].get("actor_anchor_frames", 0)
        variants.append(f"actor anchor {anchor:g}" + (f" over {over:,} frames" if over else ""))
    if config["baseline"] in ("automaton", "crm") and config["dfa_source"] == "ground_truth":
        variants.append("true DFA")
    # the offline dataset in a teacherless student's replay: RLPD's symmetric sampling, or DQfD's
    # demonstrations with its large margin (and pre-training)
    node = config["algo"]
    if not config["distill"] and node.get("offline_ratio", 0.0):
        if node.get("demo_margin", 0.0):
            parts = [f"DQfD, margin {node['demo_margin']:g}", f"λ {node.get('demo_weight', 1.0):g}"]
        else:
            parts = ["RLPD"]
        parts.append(f"offline share {node['offline_ratio']:g}")
        if node.get("offline_episodes", "all") != "all":
            parts.append(f"{node['offline_episodes']} episodes")
        if node.get("pretrain_updates", 0):
            parts.append(f"{node['pretrain_updates']:,} pre-training updates")
        variants.append(", ".join(parts))
    # the bidirectional loop (runs made before loop existed were one-shot) and the offline
    # dataset's size where it is not that loop's default
    loop = config.get("loop", {}).get("mode", "once")
    if loop != "once":
        variants.append(loop)
    collects = (config["baseline"] in ("automaton", "crm") and config["dfa_source"] == "learned") or (
        config["distill"] and source_role(config["env"].get("surrogate_source", defaults.env.surrogate_source))
        == "student")
    episodes = config.get("dataset", {}).get("episodes")
    if collects and episodes is not None and episodes != todays_loop_setting(loop, "dataset.episodes"):
        variants.append(f"{episodes:,} episodes")
    learner = config.get("automaton", {}).get("learner", "rpni")  # runs made before the option: RPNI
    learned = config["baseline"] in ("automaton", "crm") and config["dfa_source"] == "learned"
    if learned and learner != todays_loop_setting(loop, "automaton.learner"):
        variants.append(learner.upper())
    # runs made before teacher_method existed had the Q-learning teacher (the schema's default)
    planned = config.get("teacher_method", defaults.teacher_method) == "planning"
    if config["distill"] and planned:
        variants.append("planned teacher")
    # a learned teacher's update batch where it is not conf/train.yaml's (runs before 2026-12-20: online)
    teacher_batch = config.get("teacher", {}).get("batch_size")
    if config["distill"] and not planned and teacher_batch is not None and teacher_batch != todays_teacher_batch():
        variants.append("online teacher" if teacher_batch == 1 else f"teacher batch {teacher_batch}")
    teacher_lr = config.get("teacher", {}).get("lr")
    if (config["distill"] and not planned and teacher_lr is not None
            and teacher_lr != env_setting(config["env"]["name"], "teacher_lr")):
        variants.append(f"teacher α={teacher_lr}")
    if config["distill"] and config.get("distill_rho", defaults.distill_rho) != defaults.distill_rho:
        variants.append(f"ρ={config['distill_rho']}")
    # a dqn student has a prior only when its surrogate's states lift through φ_s (train.py)
    lifted = source_role(config["env"].get("surrogate_source", defaults.env.surrogate_source)) == "student"
    no_init = {"qlearning": "no table init", "ddpg": "no prior", "td3": "no prior",
               "dqn": "no prior" if lifted else None}.get(algo)
    if config["distill"] and not config.get("distill_init", defaults.distill_init) and no_init:
        variants.append(no_init)
    # which surrogate, where the run recorded it (every run since surrogate_source existed)
    if config["distill"] and config["env"].get("surrogate_source") == "teacher_env":
        variants.append("teacher map")
    if config.get("student_reward", defaults.student_reward) == "env":
        variants.append("env reward")
    if config["distill"]:
        # a grid surrogate's coarsening where it is not today's for this transfer
        today = todays_config(config["env"].get("name"), algo, transfer)
        usual = None if today is None else today.env.factor
        factor = config["env"].get("factor")
        if lifted and usual is not None and factor is not None and factor != usual:
            variants.append(f"φ_s {factor}×{factor}")
        # a continuous surrogate's grid and an actor-critic's actor start where they are not
        # today's (runs before 2026-12-21: the 5×5 grid and the actor greedy on the critic)
        grid = config["env"].get("grid_shape", defaults.env.grid_shape)
        if today is not None and list(grid) != list(today.env.grid_shape):
            variants.append(f"φ_s {grid[0]}×{grid[1]}")
        has_actor_start = transfer == "lifted" or (transfer == "paper" and config.get("distill_init", True))
        if today is not None and algo in ("ddpg", "td3") and has_actor_start:
            actor_start = config["algo"].get("actor_start", "ascent")
            if actor_start != today.algo.actor_start:
                variants.append({"ascent": "actor greedy on the critic", "clone": "actor cloned"}[actor_start])
        # a DQN network's prior fit where it is not today's (runs before 2026-12-22: 3,000 steps)
        if today is not None and algo == "dqn" and has_actor_start and lifted:
            steps = config["algo"].get("prior_steps", 3000)
            if steps != today.algo.prior_steps:
                variants.append(f"prior fit {steps:,} steps")
        # a student with a start from the teacher: its uniform-random frames where they are not
        # today's (runs before 2026-12-21: algo.init_random_frames)
        def random_frames(node) -> int:  # what the student took: transfer_random_frames, else algo's
            given = node.get("transfer_random_frames")
            return node["algo"].get("init_random_frames", 0) if given is None else given

        if today is not None and has_actor_start and random_frames(config) != random_frames(today):
            variants.append(f"{random_frames(config):,} random frames")
        # the starting ε of a student with a start from the teacher (advice has none) where it is
        # not today's default for this transfer: the run's own algo.eps_end for a state-level one
        epsilon = config.get("transfer_epsilon")
        expected = None if transfer == "paper" else config["algo"].get("eps_end")
        if transfer != "advice" and epsilon != expected:
            variants.append(f"ε₀={config['algo'].get('eps_init', 1.0) if epsilon is None else epsilon}")
        # how a student with a start from the teacher is fine-tuned, where it is not today's
        # (runs before 2026-12-22: algo.lr, Adam's ε 1e-8 and its own replay only)
        if today is not None and has_actor_start:
            for key, field, default, label in (("transfer_lr", "lr", None, "lr"),
                                               ("transfer_adam_eps", "adam_eps", 1e-8, "Adam ε"),
                                               ("transfer_offline_ratio", "offline_ratio", 0.0, "offline share")):
                def took(node) -> float | None:  # what the student took: the transfer_ setting, else algo's
                    given = node.get(key)
                    return node["algo"].get(field, default) if given is None else given

                if took(config) is not None and took(config) != took(today):  # None: a run that kept no lr
                    variants.append(f"{label} {took(config):g}")
    # the reward node (runs stored before it: the env node's coefficients, k = 1 before it existed)
    reward = {**OmegaConf.to_container(defaults.reward), **run_identity(config)["reward"]}
    if not reward["shaping"]:
        variants.append("no shaping")
    elif reward["shaping_scale"] != env_reward_setting(config["env"].get("name", ""), "shaping_scale"):
        variants.append(f"shaping ×{reward['shaping_scale']:g}")
    return name + (f" ({', '.join(variants)})" if variants else "")


def offline_frames(summary: dict) -> int:
    """Env frames spent before the student's first: its env's offline dataset, and the teacher
    map's frames where the surrogate was counted there (``surrogate_source=teacher_env``):
    ``summary["frames"]["before_student"]``, recomputed for runs made before it was recorded."""
    if "frames" in summary:
        return summary["frames"]["before_student"]
    surrogate = summary.get("surrogate", {})
    teacher_map = surrogate["transitions"] if surrogate and source_role(surrogate["source"]) == "teacher" else 0
    return summary.get("dataset", {}).get("steps", 0) + teacher_map


def load_runs(roots: list[Path]) -> list[dict]:
    runs = []
    for root in roots:
        for path in sorted(root.rglob("summary.json")):
            summary = json.loads(path.read_text())
            if "student" not in summary:
                continue  # a stop_after run
            curve = read_csv(path.parent / "student_metrics.csv")
            timings = path.parent / "timings.json"
            config = summary["config"]
            student, teacher = summary["student"], summary.get("teacher", {})
            # the DFA the student ended with: in rounds the last one re-learned, else the one learned
            dfa = summary["rounds"] if "rounds" in summary else {
                "dfa_states": summary.get("dfa", {}).get("states"),
                "equivalent_to_truth": summary.get("dfa", {}).get("equivalent_to_truth")}
            runs.append({
                "dir": str(path.parent), "env": config["env"]["name"], "algo": config["algo"]["algo"],
                "method": method_name(config), "seed": config["seed"],
                "budget": student["frames"],
                "frames_to_90": student["frames_to_90"] if student["frames_to_90"] is not None else student["frames"],
                "reached": student["frames_to_90"] is not None,
                "final_success": student["success_rate"], "auc": student["success_auc"],
                "offline_frames": offline_frames(summary),
                "dfa_states": dfa["dfa_states"], "dfa_equivalent": dfa["equivalent_to_truth"],
                # exact where train.py computed it, else its greedy evaluation
                "teacher_success": teacher.get("success_exact", teacher.get("success_rate")),
                # runs made before train.py recorded it have no "code"
                "commit": (summary.get("code") or {}).get("commit") or "unknown",
                "seconds": json.loads(timings.read_text()) if timings.exists() else {},
                "curve": curve,
            })
    return runs


def unfinished_runs(roots: list[Path]) -> list[str]:
    """The run directories under ``roots`` that a run started (``run.json``) and never finished
    (no ``summary.json``: killed, failed or still running): the tables leave them out."""
    return sorted(str(path.parent) for root in roots for path in root.rglob("run.json")
                  if not (path.parent / "summary.json").exists())


def unfinished_note(dirs: list[str]) -> str:
    """The report's line naming the runs it left out unfinished ('' when there are none)."""
    if not dirs:
        return ""
    return (f"Left out: {len(dirs)} unfinished run{'s' * (len(dirs) > 1)} (a `run.json` but no `summary.json`: killed, "
            "failed or still running; `resume=true` continues one):\n\n" + "\n".join(f"* {d}" for d in dirs) + "\n")


def fmt(centre: float, low: float, high: float, digits: int = 2, thousands: bool = False) -> str:
    if thousands:
        return f"{centre / 1e3:.0f}k [{low / 1e3:.0f}k, {high / 1e3:.0f}k]"
    return f"{centre:.{digits}f} [{low:.{digits}f}, {high:.{digits}f}]"


def tables(runs: list[dict]) -> str:
    groups: dict[tuple, list[dict]] = defaultdict(list)
    for run in runs:
        groups[(run["env"], run["algo"], run["method"])].append(run)
    lines = ["| env | algo | method | seeds | frames to 90% (IQM, 95% CI) | offline + student frames to 90% | "
             "reached | final success | AUC | offline frames | DFA states (= truth) | teachers ≥ 90% | student s |",
             "|---|---|---|---:|---|---|---:|---|---|---:|---|---:|---:|"]
    for (env, algo, method), group in sorted(groups.items()):
        group.sort(key=lambda r: r["seed"])
        col = {k: np.array([r[k] for r in group], dtype=float) for k in ("frames_to_90", "final_success", "auc")}
        # what a method costs in env frames: the offline data it was built from and the student's
        total = col["frames_to_90"] + np.array([r["offline_frames"] for r in group], dtype=float)
        dfa = [r for r in group if r["dfa_states"] is not None]
        equivalent = sum(bool(r["dfa_equivalent"]) for r in dfa)
        dfa_text = (f"{sorted({r['dfa_states'] for r in dfa})} ({equivalent}/{len(dfa)})"
                    if dfa else "—")
        taught = [r["teacher_success"] for r in group if r["teacher_success"] is not None]
        teachers = f"{sum(t >= 0.9 for t in taught)}/{len(taught)}" if taught else "—"
        seconds = np.median([r["seconds"].get("student", float("nan")) for r in group])
        lines.append(
            f"| {env} | {algo} | {method} | {len(group)} | {fmt(*bootstrap_ci([col['frames_to_90']]), thousands=True)} "
            f"| {fmt(*bootstrap_ci([total]), thousands=True)} | {sum(r['reached'] for r in group)}/{len(group)} "
            f"| {fmt(*bootstrap_ci([col['final_success']]))} "
            f"| {fmt(*bootstrap_ci([col['auc']]))} | {int(np.median([r['offline_frames'] for r in group])):,} "
            f"| {dfa_text} | {teachers} | {seconds:.0f} |")
    # Across envs: stratified bootstrap over each env's seeds.
    across: dict[tuple, dict[str, list[dict]]] = defaultdict(lambda: defaultdict(list))
    for run in runs:
        across[(run["algo"], run["method"])][run["env"]].append(run)
    lines += ["", "| algo | method | envs | runs | final success (IQM, stratified 95% CI) | AUC |",
              "|---|---|---:|---:|---|---|"]
    for (algo, method), by_env in sorted(across.items()):
        # envs by name and seeds in order: the draws must not depend on the order of the paths given
        ordered = [sorted(rs, key=lambda r: r["seed"]) for _, rs in sorted(by_env.items())]
        strata = {k: [np.array([r[k] for r in rs], dtype=float) for rs in ordered] for k in ("final_success", "auc")}
        lines.append(f"| {algo} | {method} | {len(by_env)} | {sum(len(v) for v in by_env.values())} "
                     f"| {fmt(*bootstrap_ci(strata['final_success']))} | {fmt(*bootstrap_ci(strata['auc']))} |")
    lines += ["", stage_seconds(groups), code_versions(groups)]
    return "\n".join(lines) + "\n"


def code_versions(groups: dict[tuple, list[dict]]) -> str:
    """Which rows mix runs of several code versions: their differences may be the code's."""
    mixed = [(key, Counter(r["commit"][:7] for r in group)) for key, group in sorted(groups.items())
             if len({r["commit"] for r in group}) > 1]
    if not mixed:
        return "Every row's runs come from one code version (`summary.json`'s `code.commit`)."
    lines = ["Rows whose runs come from more than one code version (commit: runs; `unknown`: made before "
             "`train.py` recorded it):", ""]
    lines += [f"* {env}, {algo}, {method}: " + ", ".join(f"{c} × {n}" for c, n in sorted(counts.items()))
              for (env, algo, method), counts in mixed]
    return "\n".join(lines)


STAGES = ("collect", "rpni", "surrogate", "teacher", "student")


def stage_seconds(groups: dict[tuple, list[dict]]) -> str:
    """Median wall-clock seconds per stage of each (env, algo, method); — where a method skips it."""
    lines = ["| env | algo | method | " + " | ".join(f"{s} s" for s in STAGES) + " | total s |",
             "|---|---|---|" + "---:|" * (len(STAGES) + 1)]
    for (env, algo, method), group in sorted(groups.items()):
        cells = []
        for stage in STAGES:
            times = [r["seconds"][stage] for r in group if stage in r["seconds"]]
            cells.append(f"{np.median(times):.1f}" if times else "—")
        total = np.median([sum(r["seconds"].get(s, 0.0) for s in STAGES) for r in group])
        lines.append(f"| {env} | {algo} | {method} | " + " | ".join(cells) + f" | {total:.0f} |")
    return "\n".join(lines)


def curve_bands(runs: list[dict], total: bool = False) -> dict[str, dict[str, tuple]]:
    """Per method: for every metric, (frames, IQM, CI low, CI high) over the seeds' curves.
    ``total``: against every env frame spent, the student's shifted by the method's median
    offline frames (the seeds' datasets differ by a few percent; a band needs one x axis)."""
    by_method: dict[str, list[dict]] = defaultdict(list)
    for run in runs:
        by_method[f"{run['algo']} {run['method']}"].append(run)
    bands = {}
    for label, group in sorted(by_method.items()):
        length = min(len(r["curve"]) for r in group)  # same config ⇒ same evaluation points
        shift = float(np.median([r["offline_frames"] for r in group])) if total else 0.0
        frames = [row["frames"] + shift for row in group[0]["curve"][:length]]
        bands[label] = {}
        for metric, _ in ROWS:
            values = np.array([[row[metric] for row in r["curve"][:length]] for r in group])
            stats = [bootstrap_ci([values[:, i]]) for i in range(length)]
            bands[label][metric] = (frames, *map(list, zip(*stats)))
    return bands


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("roots", nargs="+", type=Path, help="sweep (or run) directories to search for summary.json")
    parser.add_argument("--out", type=Path, help="write the tables here (markdown) and runs.csv beside it")
    parser.add_argument("--figures", type=Path,
                        help="write one learning-curve figure per env and algo into this folder")
    args = parser.parse_args(argv)
    for root in args.roots:
        if not root.is_dir():
            parser.error(f"{root} is not a directory")
    runs, unfinished = load_runs(args.roots), unfinished_runs(args.roots)
    if not runs:
        parser.error("no finished train.py run (summary.json with a student stage) under "
                     f"{[str(r) for r in args.roots]}" + (f"; unfinished: {unfinished}" if unfinished else ""))
    text = tables(runs) + ("\n" + unfinished_note(unfinished) if unfinished else "")
    print(text)
    if args.out is not None:
        write_atomic(args.out, text.encode())
        stream = io.StringIO()
        fields = ["env", "algo", "method", "seed", "budget", "frames_to_90", "reached", "final_success", "auc",
                  "offline_frames", "dfa_states", "dfa_equivalent", "teacher_success", *(f"{s}_s" for s in STAGES),
                  "commit", "dir"]
        writer = csv.DictWriter(stream, fieldnames=fields, extrasaction="ignore")
        writer.writeheader()
        for run in sorted(runs, key=lambda r: (r["env"], r["algo"], r["method"], r["seed"])):
            writer.writerow({**run, **{f"{s}_s": run["seconds"].get(s, "") for s in STAGES}})
        write_atomic(args.out.with_name("runs.csv"), stream.getvalue().encode())
    if args.figures is not None:
        args.figures.mkdir(parents=True, exist_ok=True)
        # One figure per env and algo: a tabular and a DQN budget (60k, 600k) share no useful x axis.
        for env, algo in sorted({(r["env"], r["algo"]) for r in runs}):
            chosen = [r for r in runs if (r["env"], r["algo"]) == (env, algo)]
            title = f"{env}, {algo}: IQM over seeds, 95% bootstrap CI"
            plot_bands(curve_bands(chosen), args.figures / f"{env}_{algo}.png", title)
            plot_bands(curve_bands(chosen, total=True), args.figures / f"{env}_{algo}_total.png", title,
                       xlabel="env frames (offline data + student)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
