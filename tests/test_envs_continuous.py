"""Continuous Dungeon Quest: geometry, disc events, optimal plan, ground-truth automaton."""

from __future__ import annotations

import math

import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st
from torchrl.envs.utils import check_env_specs, step_mdp

from torchrl_automaton.automata import Output
from torchrl_automaton.envs import ContinuousEnv, GridEnv, make_env
from torchrl_automaton.envs.continuous import plan_through_discs

torch.set_num_threads(1)


def _env(**kw) -> ContinuousEnv:
    return make_env("dungeon_quest_continuous", **kw)


def _step(env, td, action):
    td["action"] = torch.as_tensor(action, dtype=torch.float32).view(*env.batch_size, 2)
    td = env.step(td)
    return td["next"].clone(), step_mdp(td)


def test_specs_and_keys():
    env = _env(batch_size=[8], seed=0)
    check_env_specs(env)
    nxt = env.rand_step(env.reset())["next"]
    assert nxt["position"].shape == (8, 2) and nxt["position"].dtype == torch.float32
    assert torch.allclose(nxt["observation"], nxt["position"] / 10.0)
    assert nxt["label"].dtype == torch.long and nxt["success"].shape == (8, 1)


def test_teacher_is_the_dungeon_quest_grid_teacher():
    teacher = _env(role="teacher", batch_size=[2])
    assert isinstance(teacher, GridEnv) and teacher.grid_shape == (5, 5)
    assert teacher.alphabet == _env().alphabet
    assert teacher.task_dfa() == _env().task_dfa()


def test_step_length_direction_and_border():
    env = _env()
    td = env.reset()  # start (0.5, 9.5)
    nxt, td = _step(env, td, [1.0, 0.0])
    assert torch.allclose(nxt["position"], torch.tensor([[1.0, 9.5]]))
    nxt, td = _step(env, td, [0.3, -0.4])  # norm 0.5 < 1: a step of 0.25
    assert torch.allclose(nxt["position"], torch.tensor([[1.15, 9.3]]), atol=1e-6)
    nxt, td = _step(env, td, [-1.0, 1.0])  # clipped to a step of 0.5 along the diagonal
    assert torch.allclose(nxt["position"], torch.tensor([[1.15 - 0.5 / math.sqrt(2), 9.3 + 0.5 / math.sqrt(2)]]),
                          atol=1e-5)
    for _ in range(3):
        nxt, td = _step(env, td, [0.0, 1.0])
    assert float(nxt["position"][0, 1]) == 10.0  # the border clips


def test_disc_event_fires_on_entry_only():
    env = _env()
    key = env.alphabet.index("key")
    dyn = env.dynamics
    k = int((dyn.symbols == key).nonzero())
    center = dyn.centers[k]
    # start just outside the key disc, step in, move inside, leave, re-enter
    outside = center + torch.tensor([-0.7, 0.0])
    td = env.reset()
    td["position"] = outside.view(1, 2)
    labels = []
    for a in ([0.8, 0.0], [0.2, 0.0], [-0.2, 0.0], [-0.8, 0.0], [0.8, 0.0]):
        nxt, td = _step(env, td, a)
        labels.append(int(nxt["label"]))
    assert labels == [key, 0, 0, 0, key]


def test_chord_through_disc_edge_does_not_count():
    env = _env()
    dyn = env.dynamics
    chest = int((dyn.symbols == env.alphabet.index("chest")).nonzero())
    c = dyn.centers[chest]
    td = env.reset()
    # from 0.566 to 0.520 from the centre; the segment passes within 0.48 of it
    td["position"] = (c + torch.tensor([-0.3, 0.48])).view(1, 2)
    nxt, _ = _step(env, td, [1.0, 0.0])
    assert not dyn.inside(nxt["position"]).any()
    assert int(nxt["label"]) == 0


@pytest.mark.parametrize("action,error,match", [
    ([[1.5, 0.0]], ValueError, r"\[-1, 1\]"),
    ([[float("nan"), 0.0]], ValueError, r"\[-1, 1\]"),
])
def test_bad_actions(action, error, match):
    env = _env()
    with pytest.raises(error, match=match):
        env.step(env.reset().set("action", torch.tensor(action)))
    with pytest.raises(TypeError, match="float tensor"):
        env.step(env.reset().set("action", torch.tensor([[1, 0]])))


def test_optimal_plan_is_certified_and_replays():
    env = _env()
    assert env.optimal_episode_length() == 51
    plan = env.optimal_actions()
    assert plan.shape == (51, 2) and plan.abs().max() <= 1.0
    td = env.reset()
    for t, a in enumerate(plan):
        nxt, td = _step(env, td, a)
        if t < len(plan) - 1:
            assert not nxt["done"].any()
    assert nxt["success"].all() and float(nxt["reward"]) == 1.0


def test_plan_through_discs_on_a_hand_checked_line():
    # start at 0, open discs (radius 0.5) centred at x = 2 and x = 5: an end point must pass
    # x = 1.5 (4 steps of 0.5 reach 2.0), then x = 4.5, which 9 steps reach only on the rim:
    # 10 steps. The lattice bound may be one lower, never higher.
    steps, lower, waypoints = plan_through_discs(torch.tensor([0.0, 0.0]),
                                                 [torch.tensor([2.0, 0.0]), torch.tensor([5.0, 0.0])], None)
    assert steps == 10 and lower in (9, 10)
    assert 1.5 < float(waypoints[0][0]) <= 2.0 and 4.5 < float(waypoints[1][0])


def test_discretize_and_next_position():
    env = _env()
    cells = env.discretize(torch.tensor([[0.5, 9.5], [9.99, 0.01], [10.0, 10.0], [0.0, 0.0]]))
    assert cells.tolist() == [0, 99, 9, 90]
    nxt = env.next_position(torch.tensor([[5.0, 5.0]]), torch.tensor([[0.0, -1.0]]))
    assert torch.allclose(nxt, torch.tensor([[5.0, 4.5]]))


def test_random_starts_avoid_discs_and_are_seeded():
    a = _env(batch_size=[256], seed=1, random_start=True)
    pos = a.reset()["position"]
    assert not a.dynamics.inside(pos).any()
    b = _env(batch_size=[256], seed=1, random_start=True)
    assert torch.equal(pos, b.reset()["position"])


@settings(max_examples=30, deadline=None)
@given(actions=st.lists(st.tuples(st.floats(-1, 1), st.floats(-1, 1)), min_size=1, max_size=40))
def test_property_inside_plane_and_labels_mark_entries(actions):
    env = _env(time_limit=1000)
    dyn = env.dynamics
    td = env.reset()
    for a in actions:
        before = td["position"].clone()
        nxt, td = _step(env, td, list(a))
        pos = nxt["position"]
        assert ((pos >= 0) & (pos <= 10)).all()
        assert float(torch.linalg.norm(pos - before)) <= 0.5 + 1e-5
        entered = dyn.inside(pos) & ~dyn.inside(before)
        expected = int(dyn.symbols[entered[0]].sum()) if entered.any() else 0
        assert int(nxt["label"]) == expected
        if nxt["done"].any():
            break


def test_dfa_accepts_exactly_the_successful_episodes():
    """Noisy 'head for the next item' policy; the DFA must agree with the env at every step."""
    torch.manual_seed(0)
    n = 512
    env = _env(batch_size=[n], seed=0, random_start=True, time_limit=150)
    dfa = env.task_dfa()
    dyn = env.dynamics
    sym = {name: i for i, name in enumerate(env.alphabet)}
    center_of = {s: dyn.centers[int((dyn.symbols == s).nonzero())] for s in sym.values() if s}
    noise = torch.linspace(0.0, 2.0, n).unsqueeze(-1)
    reckless = (torch.arange(n) % 4 == 0).unsqueeze(-1)  # these rows charge the dragon at once
    q = torch.zeros(n, dtype=torch.long)
    counts = {"success": 0, "failure": 0, "timeout": 0}
    td = env.reset()
    for _ in range(600):
        key, sword, shield = td["task_flags"].unbind(-1)
        target = torch.where(
            (~key).unsqueeze(-1), center_of[sym["key"]],
            torch.where((~sword).unsqueeze(-1), center_of[sym["chest"]],
                        torch.where((~shield).unsqueeze(-1), center_of[sym["shield"]], center_of[sym["dragon"]])))
        target = torch.where(reckless, center_of[sym["dragon"]], target)
        heading = target - td["position"]
        heading = heading / torch.linalg.norm(heading, dim=-1, keepdim=True).clamp_min(1e-6)
        action = (heading + noise * torch.randn(n, 2)).clamp(-1, 1)
        td, td_next = env.step_and_maybe_reset(td.set("action", action))
        nxt = td["next"]
        q = dfa.delta[q, nxt["label"]]
        success = nxt["success"].squeeze(-1)
        failure = nxt["terminated"].squeeze(-1) & ~success
        assert torch.equal(dfa.outputs[q] == Output.ACCEPT, success)
        assert torch.equal(dfa.outputs[q] == Output.DEAD, failure)
        counts["success"] += int(success.sum())
        counts["failure"] += int(failure.sum())
        counts["timeout"] += int(nxt["truncated"].sum())
        q = torch.where(nxt["done"].squeeze(-1), 0, q)
        td = td_next
    assert sum(counts.values()) >= 1000
    assert counts["success"] >= 50 and counts["failure"] >= 50 and counts["timeout"] >= 10


def test_render():
    env = _env(batch_size=[2])
    td = env.reset()
    assert env.render(td).shape == (320, 320, 3)
    text = env.render(td, mode="text")
    assert text.splitlines()[0][0] == "A" and "D" in text
