"""Offline data and the surrogate teacher: throughput, fidelity and RPNI recovery vs dataset size.

    python benchmarks/surrogate.py              # every table (about two minutes on 2 cores)
    python benchmarks/surrogate.py --quick      # small sizes and few seeds, a smoke run
    python benchmarks/surrogate.py --only speed # or: collect, fidelity, rpni
    python benchmarks/surrogate.py --only rpni-sweep --seeds 100   # minimum size for RPNI

Tables (markdown, printed):

* ``speed``: SurrogateEnv env-steps/s on one CPU thread, ``rand_action`` +
  ``step_and_maybe_reset`` (what a Collector does per step, as in ``benchmarks/envs.py``), at
  batch 1 and 1024, for models of 25, 100 and 400 abstract states; best of 3.
* ``collect``: dataset collection rate (episodes/s and steps/s) of ``collect_dataset`` on
  Dungeon Quest (student, 10×10) at batch 1024 with the default behaviour; best of 3.
* ``fidelity``: Dungeon Quest, as a function of the number of episodes: the fraction of
  reachable ``(s, a)`` never visited and the total-variation distance between T̂ and the true
  abstract kernel over visited pairs, for three surrogates: the teacher map's own cells
  (``teacher_env``), the student's 10×10 cells, and the student's data coarsened to 5×5
  (``student_abstracted``); mean over seeds.
* ``rpni``: for the same sizes, how many seeds' student datasets make RPNI recover an automaton
  equivalent to the ground-truth task DFA (``DFA.equivalent``).
* ``rpni-sweep`` (only on request): the same count over many seeds (``--seeds``, default 100;
  seeds 1000 onwards, disjoint from the other tables) around the default size, to find the
  smallest size that works for every seed.
"""

from __future__ import annotations

import argparse
import platform
import statistics
import time

import torch

torch.set_num_threads(1)

from collector_rate import loop_rate  # noqa: E402  (benchmarks/ is on sys.path)

from torchrl_automaton.automata import rpni  # noqa: E402
from torchrl_automaton.data import DEFAULT_NUM_EPISODES, collect_dataset  # noqa: E402
from torchrl_automaton.envs import make_env  # noqa: E402
from torchrl_automaton.surrogate import (  # noqa: E402
    GridCoarsening,
    SurrogateEnv,
    TransitionModel,
    kernel_fidelity,
    true_abstract_kernel,
)


def speed_table(repeats: int, steps: int) -> str:
    models = {
        "dungeon_quest 10×10 → 5×5 (S=25)": ("dungeon_quest", GridCoarsening((10, 10), 2)),
        "dungeon_quest 10×10 identity (S=100)": ("dungeon_quest", None),
        "building_bridge 20×20 identity (S=400)": ("building_bridge", None),
    }
    rows = ["| surrogate model | batch 1 (steps/s) | batch 1024 (steps/s) |", "|---|---:|---:|"]
    for label, (name, phi) in models.items():
        data = collect_dataset(name, num_episodes=1000, seed=0)
        model = TransitionModel.from_dataset(data, phi, alpha=0.1)
        one = SurrogateEnv(model, time_limit=data.meta["time_limit"], batch_size=[1], seed=0)
        big = SurrogateEnv(model, time_limit=data.meta["time_limit"], batch_size=[1024], seed=0)
        r1 = max(loop_rate(one, steps * 4) for _ in range(repeats))
        r1024 = max(loop_rate(big, steps) for _ in range(repeats))
        rows.append(f"| {label} | {r1:,.0f} | {r1024:,.0f} |")
    return "\n".join(rows)


def collect_table(repeats: int, sizes: list[int]) -> str:
    rows = ["| episodes | batch | wall time (s) | episodes/s | steps/s | successes | failures | time-outs |",
            "|---:|---:|---:|---:|---:|---:|---:|---:|"]
    for n in sizes:
        best, data = float("inf"), None
        for _ in range(repeats):
            start = time.perf_counter()
            data = collect_dataset("dungeon_quest", num_episodes=n, batch_size=1024, seed=0)
            best = min(best, time.perf_counter() - start)
        s = data.summary()
        rows.append(f"| {n:,} | {min(1024, n)} | {best:.2f} | {n / best:,.0f} | {s.steps / best:,.0f} | "
                    f"{s.successes:,} | {s.failures:,} | {s.timeouts:,} |")
    return "\n".join(rows)


def fidelity_and_rpni_tables(sizes: list[int], seeds: int) -> tuple[str, str]:
    student, teacher = make_env("dungeon_quest"), make_env("dungeon_quest", "teacher")
    truth = student.task_dfa()
    phi = GridCoarsening((10, 10), 2)
    kernels = {
        "teacher": true_abstract_kernel(teacher),
        "fine": true_abstract_kernel(student),
        "coarse": true_abstract_kernel(student, phi),
    }
    fid_rows = [
        ("| episodes | teacher 5×5: unvisited | TV mean α=1 | student 10×10: unvisited | TV mean α=1 | "
         "student → 5×5: unvisited | TV mean α=0 | TV max α=0 |"),
        "|---:|---:|---:|---:|---:|---:|---:|---:|",
    ]
    rpni_rows = ["| episodes | successes in D (mean) | RPNI = true DFA | learned states (min–max) | RPNI time (s) |",
                 "|---:|---:|---:|---:|---:|"]
    for n in sizes:
        acc = {k: [] for k in ("t_un", "t_tv", "f_un", "f_tv", "c_un", "c_tv", "c_max")}
        hits, states, succ, rpni_s = 0, [], [], []
        for seed in range(seeds):
            data = collect_dataset("dungeon_quest", num_episodes=n, seed=seed)
            tdata = collect_dataset("dungeon_quest", "teacher", num_episodes=n, seed=seed)
            t = kernel_fidelity(TransitionModel.from_dataset(tdata, alpha=1.0), *kernels["teacher"])
            f = kernel_fidelity(TransitionModel.from_dataset(data, alpha=1.0), *kernels["fine"])
            c = kernel_fidelity(TransitionModel.from_dataset(data, phi, alpha=0.0), *kernels["coarse"])
            for key, value in (("t_un", t.unvisited_fraction), ("t_tv", t.tv_mean), ("f_un", f.unvisited_fraction),
                               ("f_tv", f.tv_mean), ("c_un", c.unvisited_fraction), ("c_tv", c.tv_mean),
                               ("c_max", c.tv_max)):
                acc[key].append(value)
            start = time.perf_counter()
            dfa = rpni(data.traces(), alphabet_size=len(data.alphabet), alphabet=data.alphabet)
            rpni_s.append(time.perf_counter() - start)
            hits += dfa.equivalent(truth) is None
            states.append(dfa.num_states)
            succ.append(data.summary().successes)
        m = {k: statistics.fmean(v) for k, v in acc.items()}
        fid_rows.append(f"| {n:,} | {m['t_un']:.1%} | {m['t_tv']:.4f} | {m['f_un']:.1%} | {m['f_tv']:.4f} | "
                        f"{m['c_un']:.1%} | {m['c_tv']:.4f} | {m['c_max']:.3f} |")
        rpni_rows.append(f"| {n:,} | {statistics.fmean(succ):.1f} | {hits}/{seeds} | {min(states)}–{max(states)} | "
                         f"{statistics.fmean(rpni_s):.3f} |")
    return "\n".join(fid_rows), "\n".join(rpni_rows)


def rpni_sweep_table(sizes: list[int], seeds: int) -> str:
    truth = make_env("dungeon_quest").task_dfa()
    rows = ["| episodes | RPNI = true DFA | collect + RPNI per seed (s) |", "|---:|---:|---:|"]
    for n in sizes:
        hits, start = 0, time.perf_counter()
        for seed in range(1000, 1000 + seeds):
            data = collect_dataset("dungeon_quest", num_episodes=n, seed=seed)
            learned = rpni(data.traces(), alphabet_size=len(data.alphabet), alphabet=data.alphabet)
            hits += learned.equivalent(truth) is None
        rows.append(f"| {n:,} | {hits}/{seeds} | {(time.perf_counter() - start) / seeds:.2f} |")
    return "\n".join(rows)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--quick", action="store_true", help="small sizes, few seeds and steps")
    parser.add_argument("--only", choices=("speed", "collect", "fidelity", "rpni", "rpni-sweep"))
    parser.add_argument("--seeds", type=int, default=None, help="seeds per dataset size (default 10; quick 2)")
    args = parser.parse_args()
    if args.only == "rpni-sweep":
        seeds = args.seeds or (5 if args.quick else 100)
        print(f"RPNI recovery sweep, dungeon_quest student data, default behaviour, {seeds} seeds\n")
        print(rpni_sweep_table([500, 1000] if args.quick else [500, 1000, 1500, 2000, 3000], seeds))
        return
    seeds = args.seeds or (2 if args.quick else 10)
    sizes = [100, 500, 2000] if args.quick else [100, 300, 1000, DEFAULT_NUM_EPISODES, 5000, 10000]
    print(f"machine: {platform.machine()}, {torch.get_num_threads()} torch thread, torch {torch.__version__}\n")
    if args.only in (None, "speed"):
        print("SurrogateEnv throughput (rand_action + step_and_maybe_reset, best of 3)\n")
        print(speed_table(1 if args.quick else 3, 100 if args.quick else 500) + "\n")
    if args.only in (None, "collect"):
        print("Dataset collection, dungeon_quest student, default behaviour (best of 3)\n")
        print(collect_table(1 if args.quick else 3, [DEFAULT_NUM_EPISODES, 10000]) + "\n")
    if args.only in (None, "fidelity", "rpni"):
        fid, rp = fidelity_and_rpni_tables(sizes, seeds)
        if args.only in (None, "fidelity"):
            print(f"Surrogate fidelity vs dataset size, dungeon_quest, mean over {seeds} seeds\n")
            print(fid + "\n")
        if args.only in (None, "rpni"):
            print(f"RPNI recovery vs dataset size, dungeon_quest student data, {seeds} seeds\n")
            print(rp + "\n")


if __name__ == "__main__":
    main()
