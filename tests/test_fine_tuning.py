"""A DQN student that starts from the teacher keeps its start: transfer_lr and
transfer_offline_ratio, the defaults of the state-level transfers."""

from __future__ import annotations

import pytest
from train_helpers import compose

from torchrl_automaton.pipeline import run
from torchrl_automaton.pipeline.artifacts import read_csv
from torchrl_automaton.pipeline.config import check

# OfficeWorld's deterministic map: from the planned start the wall-bump action's Q is one step's
# discount (~0.01) below the best move's in many cells, so a little drift flips the greedy path.
# Seed 0 fine-tuned at Adam's ε 1e-8 drops to 0% at its first updates (2,048 frames), from a
# start fitted in 3,000 steps (the default before algo.prior_steps=20,000; greedy as the teacher on
# every dataset state, MSE 1.4e-5). From the default's closer fit (MSE 2.6e-7) ε 1e-8 held too.
NEAR_TIES = ("env=officeworld", "algo=dqn", "dataset.batch_size=1000", "env.frames.dqn=6144", "algo.prior_steps=3000",
             "algo.eval_every=1024", "env.eval_random_starts=0", "progress=false", "logger=none", "seed=0")


def _successes(out, *overrides) -> list[float]:
    """The student's greedy success at each evaluation of the run."""
    run(compose(*NEAR_TIES, *overrides), out)
    return [row["success_rate"] for row in read_csv(out / "student_metrics.csv")]


def test_the_default_fine_tuning_keeps_the_start_through_near_ties(tmp_path):
    successes = _successes(tmp_path / "default")
    assert successes[0] == 1.0  # the start itself
    assert min(successes) >= 0.9, successes


def test_the_same_start_fine_tuned_with_adams_default_epsilon_loses_it(tmp_path):
    """The default at Adam's ε 1e-8 (transfer_adam_eps=null): its first updates, at 2,048 frames,
    flip the greedy path, which is what the test above would catch."""
    successes = _successes(tmp_path / "eps", "transfer_adam_eps=null")
    assert successes[0] == 1.0
    assert min(successes[1:]) < 0.9, successes


@pytest.mark.parametrize("overrides, lr, ratio", [
    ((), 5e-5, 0.5),                              # a DQN student from the lifted teacher
    (("transfer=advice",), None, None),           # advice gives the student no start to fine-tune
    (("transfer=paper",), None, None),            # the paper's Q_avg blend: its own loss
    (("algo=qlearning",), None, None),            # a table keeps its α
    (("algo=td3", "env=dungeon_quest_continuous"), None, None),  # not measured for actor-critics
])
def test_the_fine_tuning_defaults_belong_to_dqn_students_of_state_level_transfers(overrides, lr, ratio):
    cfg = compose(*overrides)
    assert (cfg.transfer_lr, cfg.transfer_offline_ratio) == (lr, ratio)


@pytest.mark.parametrize("given", ["transfer_lr=1e-4", "transfer_adam_eps=1e-4", "transfer_offline_ratio=0.25"])
@pytest.mark.parametrize("overrides", [("distill=false",), ("transfer=advice",)])
def test_fine_tuning_a_student_without_a_start_is_refused(given, overrides):
    cfg = compose("env=officeworld", *overrides, given)
    with pytest.raises(ValueError, match=f"{given.split('=')[0]} sets .* of a student that starts from the teacher"):
        check(cfg, env_group="officeworld", overrides=[*overrides, given])
    check(cfg, env_group="officeworld", overrides=list(overrides))  # the default's null passes
