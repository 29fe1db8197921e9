"""What a tabular student's Q-table holds per automaton state at the end of its runs.

    python experiments/student_values.py docs/results/sweeps/ablations/noinit docs/results/sweeps/ablations/rho

Every run directory under the given paths that holds a tabular ``student.pt`` (the table
``Q[position, ω, action]`` that ``train.py`` saves for ``algo=qlearning``) gives one row: its seed,
its last greedy success rate and, per automaton state ω, ``n`` (how many positions the student
ever updated in ω: entries still exactly 0 count as never updated, and with a table
initialisation every position the teacher's level reached counts) and the mean over them of
``max_a Q``. A distilled run also shows the teacher's count-weighted ``Q_avg`` per ω, the level a
table initialisation starts every position at. ``docs/RESULTS.md`` uses it to show why the target
blend alone, from a zero table, stops the student: see "Why: the ablations".
"""

from __future__ import annotations

import argparse
import csv
import json
import sys
from pathlib import Path

import torch

from torchrl_automaton._atomic import torch_load_safe
from torchrl_automaton.objectives import AutomatonQ, init_table_from_automaton_q

TABLE_SUFFIX = ".table"


def load_table(run: Path) -> tuple[torch.Tensor, torch.Tensor | None]:
    """``(Q [positions, ω, actions], per-ω teacher level or None)`` of the run's ``student.pt``."""
    state = torch_load_safe(run / "student.pt", "student file")  # tensors and plain containers only
    loss = state.get("loss") if isinstance(state, dict) else None
    if not isinstance(loss, dict):
        raise ValueError(f"{run / 'student.pt'}: expected a dict with a 'loss' state dict, got {type(state).__name__}")
    tables = [v for k, v in loss.items() if k.endswith(TABLE_SUFFIX) and isinstance(v, torch.Tensor) and v.ndim == 3]
    if len(tables) != 1:
        raise ValueError(f"{run / 'student.pt'}: expected one tabular Q [positions, ω, actions], "
                         f"found {len(tables)} (is this an algo=qlearning run?)")
    q_avg, counts = loss.get("_value_estimator.q_avg"), loss.get("_value_estimator.teacher_counts")
    level = None
    if q_avg is not None and counts is not None:
        if q_avg.shape[0] != tables[0].shape[1]:
            raise ValueError(f"{run / 'student.pt'}: the teacher's Q_avg has {q_avg.shape[0]} automaton states, "
                             f"the student's table {tables[0].shape[1]}")
        # the level the table initialisation writes; NaN where the teacher never was
        unset = torch.full((1, q_avg.shape[0], 1), torch.nan, dtype=torch.float64)
        level = init_table_from_automaton_q(unset, AutomatonQ(q_avg, counts))[0, :, 0]
    return tables[0].double(), level


def last_success(run: Path) -> float:
    with open(run / "student_metrics.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    if not rows:
        raise ValueError(f"{run / 'student_metrics.csv'} has no evaluation rows")
    return float(rows[-1]["success_rate"])


def summarize(run: Path) -> dict:
    table, level = load_table(run)
    touched = (table != 0).any(-1)  # [positions, ω]
    best = table.max(-1).values
    per_state = []
    for omega in range(table.shape[1]):
        n = int(touched[:, omega].sum())
        mean = best[touched[:, omega], omega].mean().item() if n else None
        per_state.append({"omega": omega, "n": n, "mean_max_q": mean,
                          "teacher_level": None if level is None or level[omega].isnan() else level[omega].item()})
    summary = run / "summary.json"
    seed = json.loads(summary.read_text()).get("config", {}).get("seed") if summary.exists() else None
    return {"seed": seed, "final_success": last_success(run), "states": per_state}


def runs_under(paths: list[Path]) -> list[tuple[str, Path]]:
    """``(the given path's name, run directory)`` of every ``student.pt`` under ``paths``."""
    found = []
    for path in paths:
        if not path.exists():
            raise ValueError(f"no such run or sweep directory: {path}")
        found += [(path.name, p.parent) for p in sorted(path.rglob("student.pt"))]
    if not found:
        raise ValueError(f"no student.pt under {', '.join(map(str, paths))}")
    return found


def table_markdown(rows: list[dict]) -> str:
    omegas = [s["omega"] for s in rows[0]["states"] if any(r["states"][s["omega"]]["n"] for r in rows)]
    head = "| runs | seed | final success | " + " | ".join(f"ω{w}: n, mean max Q (teacher)" for w in omegas) + " |"
    lines = [head, "|" + "---|" * (3 + len(omegas))]
    for r in rows:
        cells = []
        for w in omegas:
            s = r["states"][w]
            mean = "—" if s["mean_max_q"] is None else f"{s['mean_max_q']:.2f}"
            teacher = "" if s["teacher_level"] is None else f" ({s['teacher_level']:.2f})"
            cells.append(f"{s['n']}, {mean}{teacher}")
        lines.append(f"| {r['group']} | {r['seed']} | {r['final_success']:.2f} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("paths", nargs="+", type=Path, help="run or sweep directories holding student.pt")
    args = parser.parse_args(argv)
    rows = [{"group": group, **summarize(run)} for group, run in runs_under(args.paths)]
    widths = {len(r["states"]) for r in rows}
    if len(widths) != 1:
        raise ValueError(f"the runs' tables have different numbers of automaton states {sorted(widths)}; "
                         "pass runs of one domain and DFA size at a time")
    print(table_markdown(rows))
    return 0


if __name__ == "__main__":
    sys.exit(main())
