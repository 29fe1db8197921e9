"""envs/feasible.py: differences between automata on label sequences a grid env can emit."""

from __future__ import annotations

import pytest
import torch

from torchrl_automaton.automata import DFA, Output
from torchrl_automaton.envs import make_env
from torchrl_automaton.envs.feasible import feasible_counterexample

GRIDS = ["dungeon_quest", "blind_craftsman", "officeworld", "building_bridge"]


@pytest.mark.parametrize("name", GRIDS)
def test_the_task_agrees_with_itself_and_a_post_episode_change_is_not_feasible(name):
    env = make_env(name)
    truth = env.task_dfa()
    assert feasible_counterexample(env, truth) is None
    # Past an accepting state the episode is over: redirecting its transitions changes only
    # sequences no episode emits, which DFA.equivalent still reports.
    accept = int(truth.accepting.nonzero()[0])
    delta = truth.delta.clone()
    delta[accept] = 0
    after = DFA(delta, truth.accepting, truth.dead, truth.alphabet)
    assert after.equivalent(truth) is not None
    assert feasible_counterexample(env, after) is None


@pytest.mark.parametrize("name", GRIDS)
def test_a_never_ending_automaton_differs_on_the_shortest_episode_to_success_or_death(name):
    env = make_env(name)
    truth = env.task_dfa()
    neutral = DFA(torch.zeros(1, len(env.alphabet), dtype=torch.long), [False], [False], env.alphabet)
    word = feasible_counterexample(env, neutral)
    assert word is not None and 0 not in word
    assert int(truth.output([word])[0]) != int(Output.NEUTRAL)
    assert all(int(truth.output([word[:i]])[0]) == int(Output.NEUTRAL) for i in range(len(word)))
    # the episode cannot be longer than the time limit: none that short reaches an end
    assert feasible_counterexample(make_env(name, time_limit=1), neutral) is None


def test_the_time_limit_bounds_the_search():
    env = make_env("dungeon_quest")
    neutral = DFA(torch.zeros(1, len(env.alphabet), dtype=torch.long), [False], [False], env.alphabet)
    steps = env.optimal_episode_length()
    assert feasible_counterexample(make_env("dungeon_quest", time_limit=steps), neutral) is not None


def test_bad_input_is_refused():
    env = make_env("dungeon_quest")
    with pytest.raises(TypeError, match="must be a DFA"):
        feasible_counterexample(env, "dfa")
    with pytest.raises(ValueError, match="symbols"):
        feasible_counterexample(env, DFA(torch.zeros(1, 2, dtype=torch.long), [False], [False]))
    with pytest.raises(TypeError, match="grid env"):
        feasible_counterexample(object(), env.task_dfa())


def test_the_summary_says_whether_the_env_can_produce_the_counterexample(tmp_path):
    from train_helpers import run_pipeline

    truth = make_env("dungeon_quest").task_dfa()
    accept = int(truth.accepting.nonzero()[0])
    delta = truth.delta.clone()
    delta[accept] = 0  # differs from the truth only past the episode's end
    DFA(delta, truth.accepting, truth.dead, truth.alphabet).save(tmp_path / "after.json")
    summary = run_pipeline(tmp_path / "after", f"dfa_path={tmp_path / 'after.json'}", "stop_after=rpni")["dfa"]
    assert summary["equivalent_to_truth"] is False and summary["counterexample"] is not None
    assert summary["equivalent_on_feasible"] is True and summary["feasible_counterexample"] is None
    # key and chest exchanged: another task, on sequences the map does produce
    names = ["chest" if n == "key" else "key" if n == "chest" else n for n in truth.alphabet]
    DFA(truth.delta, truth.accepting, truth.dead, names).save(tmp_path / "swapped.json")
    summary = run_pipeline(tmp_path / "swapped", f"dfa_path={tmp_path / 'swapped.json'}", "stop_after=rpni")["dfa"]
    assert summary["equivalent_on_feasible"] is False and summary["feasible_counterexample"]
