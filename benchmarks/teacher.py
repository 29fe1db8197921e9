"""The teacher's gap to its surrogate's optimum, per grid domain, surrogate source and teacher.

Runs ``experiments/train.py ... stop_after=teacher`` (collect → RPNI → surrogate → teacher, the
user's own command) for every combination and reads the exact greedy success of the teacher and
the surrogate's optimum from each ``summary.json`` and the teacher stage's seconds from
``timings.json``. The anchor of each row is the surrogate's own optimum (``success_optimal``).

    python benchmarks/teacher.py                        # 4 domains × 2 sources × 2 teachers × 3 seeds
    python benchmarks/teacher.py --seeds 1 --envs officeworld --extra reward.step_cost=0.02
"""

from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import sys
import tempfile
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
GRIDS = ("dungeon_quest", "officeworld", "blind_craftsman", "building_bridge")
SOURCES = ("student_abstracted", "teacher_env")
TEACHERS = ("qlearning", "planning")


def one(env: str, source: str, teacher: str, seed: int, extra: list[str], out: Path) -> dict:
    run_dir = out / f"{env}-{source}-{teacher}-{'_'.join(extra)}-{seed}"
    command = [sys.executable, str(ROOT / "experiments" / "train.py"), f"env={env}", "algo=qlearning",
               f"env.surrogate_source={source}", f"teacher_method={teacher}", "stop_after=teacher", f"seed={seed}",
               "logger=none", "progress=false", *extra, f"hydra.run.dir={run_dir}"]
    result = subprocess.run(command, cwd=ROOT, capture_output=True, text=True)
    if result.returncode != 0:
        raise RuntimeError(f"{' '.join(command)} failed:\n{result.stderr[-2000:]}")
    teacher_summary = json.loads((run_dir / "summary.json").read_text())["teacher"]
    return {"exact": teacher_summary["success_exact"], "optimal": teacher_summary["success_optimal"],
            "seconds": json.loads((run_dir / "timings.json").read_text())["teacher"]}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--seeds", type=int, default=3)
    parser.add_argument("--envs", nargs="+", default=list(GRIDS), choices=GRIDS)
    parser.add_argument("--teachers", nargs="+", default=list(TEACHERS), choices=TEACHERS)
    parser.add_argument("--extra", nargs="*", default=[], help="more train.py overrides for every run")
    parser.add_argument("--jobs", type=int, default=2, help="runs at a time")
    args = parser.parse_args()
    cases = [(env, source, teacher, seed) for env in args.envs for source in SOURCES for teacher in args.teachers
             for seed in range(args.seeds)]
    with tempfile.TemporaryDirectory() as tmp, ThreadPoolExecutor(args.jobs) as pool:
        results = list(pool.map(lambda case: one(*case, args.extra, Path(tmp)), cases))
    rows = {}
    for (env, source, teacher, seed), result in zip(cases, results):
        rows.setdefault((env, source, teacher), []).append(result)
    extra = " ".join(args.extra) or "(none)"
    print(f"extra overrides: {extra}; seeds 0–{args.seeds - 1}; {args.jobs} runs at a time\n")
    print("| env | surrogate | teacher | exact success per seed | surrogate optimum per seed | largest gap (points) "
          "| teacher stage (s, median) |")
    print("|---|---|---|---|---|---:|---:|")
    for (env, source, teacher), runs in rows.items():
        exact = " / ".join(f"{r['exact']:.1%}" for r in runs)
        optimal = " / ".join(f"{r['optimal']:.1%}" for r in runs)
        gap = max(100 * (r["optimal"] - r["exact"]) for r in runs)
        seconds = statistics.median(r["seconds"] for r in runs)
        print(f"| {env} | {source} | {teacher} | {exact} | {optimal} | {gap:.1f} | {seconds:.2f} |")


if __name__ == "__main__":
    main()
