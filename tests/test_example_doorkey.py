"""The shipped third-party example, MiniGrid DoorKey (``examples/doorkey``): its factory satisfies
the env protocol, and the whole pipeline runs on it from the example's config dir, as
``PYTHONPATH=examples/doorkey python experiments/train.py --config-dir examples/doorkey/conf
env=doorkey algo=qlearning`` runs it."""

from __future__ import annotations

import sys

import pytest
import torch
from torchrl.envs.utils import check_env_specs
from train_helpers import ROOT, compose, error_text, run_pipeline

from torchrl_automaton.envs import LabelledEnv, check_env_protocol
from torchrl_automaton.pipeline import run

EXAMPLE = ROOT / "examples" / "doorkey"
# The seed-0 layout: the agent at (1, 3) facing west, the key north of it, the locked door at
# (2, 1), the goal at (3, 3). Action indices: left, right, forward, pickup, toggle.
OPTIMAL = (1, 3, 2, 2, 1, 4, 2, 2, 1, 2, 2)

torch.set_num_threads(1)


@pytest.fixture
def doorkey(monkeypatch):
    """The example's module, imported as the README's PYTHONPATH=examples/doorkey makes it importable."""
    monkeypatch.syspath_prepend(str(EXAMPLE))
    import doorkey_env

    return doorkey_env


def test_the_factory_builds_a_protocol_env_that_plays_the_task(doorkey):
    env = doorkey.make("student", batch_size=2, seed=0)
    assert isinstance(env, LabelledEnv) and check_env_protocol(env) is env
    check_env_specs(env)
    assert env.alphabet == ("none", "key", "door", "goal") and env.time_limit == 250
    assert env.task_dfa() == doorkey.task_dfa() and env.observation_spec["observation"].shape == (2, 75)
    assert int(env.observation_spec["position"].space.n) == doorkey.NUM_POSITIONS == 400
    out = env.rollout(len(OPTIMAL), actions=[torch.tensor([a, a]) for a in OPTIMAL])
    assert out["next", "label"][0].tolist() == [0, 1, 0, 0, 0, 2, 0, 0, 0, 0, 3]
    assert out["next", "success"][:, :, 0].tolist() == [[False] * 10 + [True]] * 2
    assert bool(out["next", "done"][0, -1]) and not out["next", "done"][0, :-1].any()
    dfa = env.task_dfa()
    assert bool(dfa.accepting[dfa.run(out["next", "label"][0])])
    # every episode is the same layout: both rows, and a second reset, start in one position
    start = ((3 * 5 + 1) * 4 + 2) * 4 + 0  # cell (1, 3), facing west (2), key on the floor
    assert out["position"][:, 0].tolist() == [start, start] and env.reset()["position"].tolist() == [start, start]
    # the stage part of position: key carried after the pickup, the door open after the toggle
    assert (out["next", "position"][0] % 4).tolist() == [0, 1, 1, 1, 1, 2, 2, 2, 2, 2, 2]
    with pytest.raises(ValueError, match="only the student env"):
        doorkey.make("teacher", batch_size=1, seed=0)


def test_progress_counts_the_door_once_unlocked(doorkey):
    grid = torch.ones(3, 5, 5, 3, dtype=torch.long)  # "empty" everywhere
    grid[:, 1, 1, 0] = doorkey.KEY
    grid[:, 2, 2, 0], grid[:, 2, 2, 2] = doorkey.DOOR, doorkey.LOCKED
    grid[:, 3, 3, 0] = doorkey.GOAL
    grid[1:, 1, 1, 0] = 1  # rows 1, 2: the key is carried
    assert doorkey.progress(grid).tolist() == [0, 1, 1]
    grid[2, 2, 2, 2] = 1  # row 2: unlocked, then closed again
    assert doorkey.progress(grid).tolist() == [0, 1, 2]
    grid[2, 3, 3, 0] = doorkey.AGENT  # the agent stands on the goal
    assert doorkey.progress(grid).tolist() == [0, 1, 3]


def test_the_script_plays_random_episodes(doorkey, monkeypatch, capsys):
    monkeypatch.setattr(sys, "argv", ["doorkey_env", "--episodes", "2"])
    doorkey.main()
    assert "2 random episodes on DoorKey-5x5 (layout 0), furthest progress" in capsys.readouterr().out


def test_the_whole_pipeline_runs_on_doorkey_from_the_example_config_dir(doorkey, tmp_path):
    # tiny budgets: short episodes, few of them, rare evaluations (each is 16 rows × time_limit steps
    # by default), and γ = 0.9, which the planned teacher's value iteration converges in ~10× fewer sweeps
    summary = run_pipeline(tmp_path / "run", "env=doorkey", "env.time_limit=40", "dataset.episodes=200",
                           "dataset.batch_size=100", "algo.eval_every=1024", "algo.eval_episodes=4", "algo.gamma=0.9",
                           config_dir=EXAMPLE / "conf")
    assert summary["config"]["env"]["factory"] == "doorkey_env:make" and summary["config"]["env"]["time_limit"] == 40
    assert summary["dataset"]["episodes"] == 200
    # DoorKey's walls force key → door → goal, so no trace tells RPNI that "goal" alone is not the
    # task: it learns "goal seen" (2 states), which differs from the 4-state truth only on words
    # the env cannot produce, such as ["goal"].
    # A gym env has no move table, so whether ["goal"] is feasible is not decided here.
    assert summary["dfa"] == {"states": 2, "true_states": 4, "equivalent_to_truth": False, "counterexample": [3],
                              "equivalent_on_feasible": None, "feasible_counterexample": None}
    assert summary["surrogate"]["source"] == "student_abstracted" and summary["surrogate"]["states"] == 400
    assert summary["teacher"]["success_rate"] == 1.0  # planned in a deterministic surrogate that saw the goal
    student = summary["student"]
    assert student["frames"] >= 2048 and 0.0 <= student["success_rate"] <= 1.0 and "frames_to_90" in student
    assert (tmp_path / "run" / "student_metrics.csv").exists()


def test_a_broken_factory_is_refused_with_the_path_it_names(doorkey, tmp_path):
    cfg = compose("env=doorkey", "algo=qlearning", "env.name=doorkey_broken", "env.factory=doorkey_env:nowhere",
                          config_dir=EXAMPLE / "conf")
    with pytest.raises(ValueError) as err:
        run(cfg, tmp_path / "broken")
    assert "env.factory='doorkey_env:nowhere': module 'doorkey_env' has no 'nowhere'" in error_text(err.value)
    cfg = compose("env=doorkey", "algo=qlearning", "env.name=doorkey_unimported",
                          "env.factory=doorkey_envs:make", config_dir=EXAMPLE / "conf")
    with pytest.raises(ValueError, match="cannot import 'doorkey_envs' .* on PYTHONPATH"):
        run(cfg, tmp_path / "unimported")
