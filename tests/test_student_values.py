"""``experiments/student_values.py``: per-ω summary of a tabular student's table, on hand-made runs."""

from __future__ import annotations

import importlib.util
import json
import sys
from pathlib import Path

import pytest
import torch

ROOT = Path(__file__).resolve().parents[1]
spec = importlib.util.spec_from_file_location("student_values_script", ROOT / "experiments" / "student_values.py")
student_values = sys.modules.setdefault("student_values_script", importlib.util.module_from_spec(spec))
spec.loader.exec_module(student_values)


def fake_run(path: Path, table: torch.Tensor, seed: int, success: float, teacher: bool = True) -> Path:
    path.mkdir(parents=True)
    loss = {"value_network_params.module.0.module.table": table}
    if teacher:
        loss["_value_estimator.q_avg"] = torch.tensor([[1.0, 3.0], [0.0, 0.0]])
        loss["_value_estimator.teacher_counts"] = torch.tensor([[1, 3], [0, 0]])
    torch.save({"loss": loss, "config": {}}, path / "student.pt")
    (path / "student_metrics.csv").write_text(f"frames,success_rate\n0,0.0\n100,{success}\n")
    (path / "summary.json").write_text(json.dumps({"config": {"seed": seed}}))
    return path


def test_summary_counts_updated_positions_and_their_mean_best_value(tmp_path):
    table = torch.zeros(3, 2, 2)
    table[0, 0] = torch.tensor([0.5, -1.0])  # best 0.5
    table[2, 0] = torch.tensor([-0.25, -0.5])  # best -0.25
    run = fake_run(tmp_path / "sweep" / "run0", table, seed=7, success=1.0)
    row = student_values.summarize(run)
    assert row["seed"] == 7 and row["final_success"] == 1.0
    assert row["states"][0] == {"omega": 0, "n": 2, "mean_max_q": pytest.approx(0.125), "teacher_level": 2.5}
    assert row["states"][1] == {"omega": 1, "n": 0, "mean_max_q": None, "teacher_level": None}


def test_main_prints_one_row_per_run_and_only_the_states_some_run_touched(tmp_path, capsys):
    table = torch.zeros(3, 2, 2)
    table[1, 0, 1] = 0.75
    fake_run(tmp_path / "a" / "s0", table, seed=0, success=0.0)
    fake_run(tmp_path / "b" / "s1", table * 2, seed=1, success=1.0, teacher=False)
    assert student_values.main([str(tmp_path / "a"), str(tmp_path / "b")]) == 0
    lines = capsys.readouterr().out.strip().splitlines()
    assert len(lines) == 4 and "ω0" in lines[0] and "ω1" not in lines[0]
    assert lines[2] == "| a | 0 | 0.00 | 1, 0.75 (2.50) |"
    assert lines[3] == "| b | 1 | 1.00 | 1, 1.50 |"


def test_bad_inputs_name_what_was_expected(tmp_path):
    with pytest.raises(ValueError, match="no such run"):
        student_values.main([str(tmp_path / "missing")])
    (tmp_path / "empty").mkdir()
    with pytest.raises(ValueError, match="no student.pt"):
        student_values.main([str(tmp_path / "empty")])
    run = tmp_path / "net"
    run.mkdir()
    torch.save({"loss": {"value_network_params.0.weight": torch.zeros(4, 2)}}, run / "student.pt")
    with pytest.raises(ValueError, match="algo=qlearning"):
        student_values.load_table(run)
    fake_run(tmp_path / "mixed" / "a", torch.zeros(3, 2, 2), seed=0, success=0.0)
    with pytest.raises(ValueError, match="Q_avg has 2 automaton states, the student's table 4"):
        student_values.load_table(fake_run(tmp_path / "wrong_teacher", torch.zeros(3, 4, 2), seed=1, success=0.0))
    fake_run(tmp_path / "mixed" / "b", torch.zeros(3, 4, 2), seed=1, success=0.0, teacher=False)
    with pytest.raises(ValueError, match="different numbers of automaton states"):
        student_values.main([str(tmp_path / "mixed")])
