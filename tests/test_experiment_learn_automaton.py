"""The student-to-teacher pipeline script, run as a user runs it."""

import json
import subprocess
import sys
from pathlib import Path

import pytest

from torchrl_automaton.automata import DFA
from torchrl_automaton.data import OfflineDataset
from torchrl_automaton.surrogate.transition_model import TransitionModel

ROOT = Path(__file__).resolve().parents[1]
SCRIPT = ROOT / "experiments" / "learn_automaton.py"


def run(*overrides, check=True):
    return subprocess.run([sys.executable, str(SCRIPT), *overrides], cwd=ROOT, capture_output=True, text=True,
                          check=check, timeout=300)


def test_writes_every_artifact_and_is_reproducible(tmp_path):
    outputs = []
    for name in ("a", "b"):
        run("env=dungeon_quest", "dataset.episodes=1500", f"hydra.run.dir={tmp_path / name}")
        outputs.append(json.loads((tmp_path / name / "summary.json").read_text()))
    out = tmp_path / "a"
    for artifact in ("dataset_summary.json", "dfa.json", "dfa.dot", "dfa.png", "surrogate_model.pt", "summary.json"):
        assert (out / artifact).is_file(), artifact
    dfa = DFA.load(out / "dfa.json")
    dataset = OfflineDataset.load(out / "dataset")
    assert dataset.num_episodes == 1500
    assert json.loads((out / "dataset_summary.json").read_text())["episodes"] == 1500
    assert (out / "dfa.png").read_bytes()[:4] == b"\x89PNG"
    model = TransitionModel.load(out / "surrogate_model.pt")
    assert model.num_states == 25  # 10×10 coarsened by 2
    summary = outputs[0]
    assert summary["dfa"]["states"] == dfa.num_states
    assert summary["dfa"]["equivalent_to_truth"] is True
    for result in outputs:
        del result["seconds"]
    assert outputs[0] == outputs[1]


@pytest.mark.parametrize("override, message", [
    ("rpni.collapse_repeats=maybe", "collapse_repeats"),
    ("datset.episodes=3", "datset"),
    ("env=nowhere", "officeworld"),  # the error lists the valid choices
    ("dataset.episodes=many", "episodes"),
])
def test_bad_config_fails_with_hydras_error(override, message):
    result = run(override, "hydra.run.dir=/tmp/never-written", check=False)
    assert result.returncode != 0
    assert message in result.stderr
    assert "[1/3]" not in result.stdout  # nothing ran
