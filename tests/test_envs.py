"""Grid benchmark envs: specs, dynamics, task semantics, ground-truth automata, errors."""

from __future__ import annotations

import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st
from torchrl.envs.utils import check_env_specs, step_mdp

from torchrl_automaton.automata import Output
from torchrl_automaton.envs import (
    ENV_NAMES,
    GridEnv,
    GridLayout,
    blind_craftsman,
    building_bridge,
    dungeon_quest,
    make_env,
    officeworld,
)

torch.set_num_threads(1)

UP, DOWN, LEFT, RIGHT = range(4)
GRID_NAMES = [n for n in ENV_NAMES if n != "dungeon_quest_continuous"]
DOMAINS = {"dungeon_quest": dungeon_quest, "blind_craftsman": blind_craftsman, "officeworld": officeworld,
           "building_bridge": building_bridge}


def walk(env: GridEnv, actions, td=None):
    """Step a batch-1 env through ``actions``; returns the list of "next" tensordicts."""
    td = env.reset() if td is None else td
    out = []
    for a in actions:
        td["action"] = torch.tensor([a])
        td = env.step(td)
        out.append(td["next"].clone())
        td = step_mdp(td)
    return out


# ---------------------------------------------------------------------------- specs
@pytest.mark.parametrize("name", ENV_NAMES)
@pytest.mark.parametrize("role", ["student", "teacher"])
@pytest.mark.parametrize("batch", [1, 8])
def test_check_env_specs(name, role, batch):
    env = make_env(name, role=role, batch_size=[batch], seed=0)
    check_env_specs(env)
    assert env.batch_size == torch.Size([batch])
    assert env.alphabet[0] == "none"


@pytest.mark.parametrize("kwargs", [{"action_one_hot": True}, {"random_start": True}, {"time_limit": 3}])
def test_check_env_specs_options(kwargs):
    check_env_specs(make_env("officeworld", batch_size=[4], seed=0, **kwargs))


def test_keys_dtypes_and_shapes():
    env = make_env("blind_craftsman", batch_size=[5], seed=0)
    nxt = env.rand_step(env.reset())["next"]
    H, W = env.grid_shape
    assert nxt["observation"].shape == (5, H + W) and nxt["observation"].dtype == torch.float32
    assert nxt["position"].shape == (5,) and nxt["position"].dtype == torch.long
    assert nxt["label"].shape == (5,) and nxt["label"].dtype == torch.long
    assert nxt["success"].shape == (5, 1) and nxt["success"].dtype == torch.bool
    assert nxt["task_flags"].shape == (5, len(env.task_flag_names)) and nxt["task_flags"].dtype == torch.bool
    assert nxt["reward"].shape == (5, 1) and nxt["reward"].dtype == torch.float32
    # the observation is the position's features only: equal cells, equal observations
    rows, cols = env.cell_to_rowcol(nxt["position"]).unbind(-1)
    expected = torch.cat([torch.nn.functional.one_hot(rows, H), torch.nn.functional.one_hot(cols, W)], -1).float()
    assert torch.equal(nxt["observation"], expected)


def test_geometry_helpers_round_trip():
    env = make_env("building_bridge")
    cells = torch.arange(env.num_cells)
    assert torch.equal(env.rowcol_to_cell(env.cell_to_rowcol(cells)), cells)
    assert env.num_cells == 400 and env.grid_shape == (20, 20)
    assert env.transition_table().shape == (400, 4)
    assert torch.equal(env.next_position(cells, torch.full_like(cells, RIGHT)), env.transition_table()[:, RIGHT])


# ---------------------------------------------------------------------------- maps
@pytest.mark.parametrize(
    "name,role,shape,obstacles",
    [("dungeon_quest", "student", (10, 10), None), ("dungeon_quest", "teacher", (5, 5), None),
     ("blind_craftsman", "student", (12, 12), 15), ("blind_craftsman", "teacher", (6, 6), 4),
     ("officeworld", "student", (9, 12), 0), ("officeworld", "teacher", (6, 9), 6),
     ("building_bridge", "student", (20, 20), 20), ("building_bridge", "teacher", (8, 8), 8)],
)
def test_map_sizes_obstacles_and_connectivity(name, role, shape, obstacles):
    layout = DOMAINS[name].layout(role)
    assert (layout.height, layout.width) == shape
    if obstacles is not None:
        assert len(layout.blocked) == obstacles
    free = {(r, c) for r in range(layout.height) for c in range(layout.width)} - set(layout.blocked)
    assert layout.reachable() == free  # no sealed-off cells
    alphabet = DOMAINS[name].ALPHABET
    assert set(layout.symbols.values()) == set(alphabet[1:])  # every event has a cell


def _reward_machines_office():
    """OfficeWorld as written in the reward machines code (x, y; up = y + 1)."""
    forbidden = set()
    for x in range(12):
        for y in (0, 3, 6):
            forbidden |= {(x, y, "down"), (x, y + 2, "up")}
    for y in range(9):
        for x in (0, 3, 6, 9):
            forbidden |= {(x, y, "left"), (x + 2, y, "right")}
    for y in (1, 7):
        for x in (2, 5, 8):
            forbidden -= {(x, y, "right"), (x + 1, y, "left")}
    for x in (1, 4, 7, 10):
        forbidden -= {(x, 5, "up"), (x, 6, "down")}
    for x in (1, 10):
        forbidden -= {(x, 2, "up"), (x, 3, "down")}
    objects = {(1, 1): "a", (1, 7): "b", (10, 7): "c", (10, 1): "d", (7, 4): "mail", (8, 2): "coffee",
               (3, 6): "coffee", (4, 4): "office", (4, 1): "plant", (7, 1): "plant", (4, 7): "plant",
               (7, 7): "plant", (1, 4): "plant", (10, 4): "plant"}
    return forbidden, objects


def test_officeworld_matches_reward_machines_code():
    forbidden, objects = _reward_machines_office()
    env = make_env("officeworld")
    moves = {"up": (UP, 0, 1), "down": (DOWN, 0, -1), "left": (LEFT, -1, 0), "right": (RIGHT, 1, 0)}
    table = env.transition_table()
    for x in range(12):
        for y in range(9):
            for name, (a, dx, dy) in moves.items():
                nx, ny = (x, y) if (x, y, name) in forbidden else (x + dx, y + dy)
                if not (0 <= nx < 12 and 0 <= ny < 9):
                    nx, ny = x, y
                assert int(table[officeworld.xy_to_cell(x, y), a]) == officeworld.xy_to_cell(nx, ny), (x, y, name)
    layout = env.layout
    assert {(c, 8 - r): s for (r, c), s in layout.symbols.items()} == objects
    assert int(env.dynamics.start) == officeworld.xy_to_cell(2, 1)


@pytest.mark.parametrize("name", sorted(DOMAINS))
@pytest.mark.parametrize("role", ["student", "teacher"])
def test_text_round_trips_through_the_parser(name, role):
    layout = DOMAINS[name].layout(role)
    parse = GridLayout.from_walled_ascii if layout.walls else GridLayout.from_ascii
    again = parse(layout.to_text(), DOMAINS[name].LEGEND)
    assert (again.height, again.width, again.start) == (layout.height, layout.width, layout.start)
    assert again.blocked == layout.blocked and again.walls == layout.walls
    assert dict(again.symbols) == dict(layout.symbols)


def test_walled_parser_rejects_bad_wall_character():
    with pytest.raises(ValueError, match="vertical wall"):
        GridLayout.from_walled_ascii("+-+-+\n|@x.|\n+-+-+", legend={})


@pytest.mark.parametrize("drawing,match", [("..\n..", "exactly one start"), ("@.\n.", "must all have"),
                                           ("@Z", "not in the legend")])
def test_plain_parser_errors(drawing, match):
    with pytest.raises(ValueError, match=match):
        GridLayout.from_ascii(drawing, legend={})


# ---------------------------------------------------------------------------- dynamics
def test_walls_and_border_block():
    env = make_env("dungeon_quest")  # start (0, 0); (0, 4) and (1, 1) are obstacles
    steps = walk(env, [UP, LEFT])
    assert [int(s["position"]) for s in steps] == [0, 0]  # border
    assert [int(s["label"]) for s in steps] == [0, 0]
    steps = walk(env, [RIGHT, RIGHT, RIGHT, RIGHT])  # (0, 3) then the obstacle at (0, 4)
    assert [int(s["position"]) for s in steps] == [1, 2, 3, 3]
    steps = walk(env, [RIGHT, DOWN])  # (0, 1) → (1, 1) is blocked
    assert int(steps[-1]["position"]) == 1
    # OfficeWorld: a thin wall between (2, 0) and (3, 0) blocks, the door at y = 1 does not
    env = make_env("officeworld")
    steps = walk(env, [DOWN, RIGHT])
    assert int(steps[-1]["position"]) == officeworld.xy_to_cell(2, 0)
    steps = walk(env, [RIGHT])
    assert int(steps[-1]["position"]) == officeworld.xy_to_cell(3, 1)


def test_event_fires_once_per_entry():
    env = make_env("dungeon_quest", role="teacher")  # @...K: the key 4 steps to the right
    key = env.alphabet.index("key")
    steps = walk(env, [RIGHT] * 4 + [RIGHT, UP, LEFT, RIGHT, RIGHT])
    labels = [int(s["label"]) for s in steps]
    # enter; bump the border twice (no move, no event); leave; re-enter: fires again
    assert labels == [0, 0, 0, key, 0, 0, 0, key, 0]
    assert steps[3]["task_flags"].tolist() == [[True, False, False]]


def test_wood_capacity_and_factory():
    env = make_env("blind_craftsman", role="teacher")  # H@...W: wood at (0, 5), factory at (3, 3)
    wood, factory = env.alphabet.index("wood"), env.alphabet.index("factory")
    to_wood = [RIGHT] * 4
    in_out_in = [DOWN, UP, DOWN, UP]  # leave and re-enter the wood source twice
    steps = walk(env, to_wood + in_out_in)
    assert [int(s["label"]) for s in steps].count(wood) == 3
    flags = dict(zip(env.task_flag_names, steps[-1]["task_flags"][0].tolist(), strict=True))
    assert flags == {"wood>=1": True, "wood>=2": True, "tools>=1": False, "tools>=2": False, "tools>=3": False}
    # to the factory: (0,5) → (3,3); three wood entries made only two tools
    steps += walk(env, [DOWN, DOWN, DOWN, LEFT, LEFT], td=_after(env, to_wood + in_out_in))
    assert int(steps[-1]["label"]) == factory
    flags = dict(zip(env.task_flag_names, steps[-1]["task_flags"][0].tolist(), strict=True))
    assert flags == {"wood>=1": False, "wood>=2": False, "tools>=1": True, "tools>=2": True, "tools>=3": False}


def _after(env, actions):
    td = env.reset()
    for a in actions:
        td["action"] = torch.tensor([a])
        td = step_mdp(env.step(td))
    return td


def test_home_without_tools_does_nothing_and_with_tools_succeeds():
    env = make_env("blind_craftsman", role="teacher")
    steps = walk(env, [RIGHT, LEFT, LEFT])  # start (0,1): right then back onto home (0,0)
    assert int(steps[-1]["label"]) == env.alphabet.index("home")
    assert not steps[-1]["done"].any() and float(steps[-1]["reward"]) == 0.0
    plan = env.optimal_actions()
    steps = walk(env, plan)
    assert steps[-1]["success"].all() and float(steps[-1]["reward"]) == 1.0 and steps[-1]["terminated"].all()
    assert not any(s["done"].any() for s in steps[:-1])


def test_plant_ends_the_episode():
    env = make_env("officeworld")
    steps = walk(env, [RIGHT, RIGHT])  # (2,1) → (3,1) → plant at (4,1)
    last = steps[-1]
    assert int(last["label"]) == env.alphabet.index("plant")
    assert last["terminated"].all() and last["done"].all() and not last["success"].any()
    assert float(last["reward"]) == 0.0


def test_dragon_kills_an_unready_hero():
    env = make_env("dungeon_quest", role="teacher")
    # key, chest (sword), no shield, then the dragon: (0,0)→(0,4)→(2,3)→(4,4)
    steps = walk(env, [RIGHT] * 4 + [DOWN, DOWN, LEFT] + [RIGHT, DOWN, DOWN])
    labels = [env.alphabet[int(s["label"])] for s in steps if int(s["label"])]
    assert labels == ["key", "chest", "dragon"]
    assert steps[-1]["terminated"].all() and not steps[-1]["success"].any()
    assert steps[-1]["task_flags"].tolist() == [[True, True, False]]
    dfa = env.task_dfa()
    assert int(dfa.output([[env.alphabet.index(s) for s in labels]])[0]) == Output.DEAD


def test_chest_without_key_fires_and_gives_nothing():
    env = make_env("dungeon_quest", role="teacher")
    steps = walk(env, [DOWN, DOWN, RIGHT, RIGHT, RIGHT])  # shield (2,0), then chest (2,3) keyless
    assert [env.alphabet[int(s["label"])] for s in steps if int(s["label"])] == ["shield", "chest"]
    assert steps[-1]["task_flags"].tolist() == [[False, False, True]]


def test_time_limit_truncates():
    env = make_env("building_bridge", time_limit=5, batch_size=[3], seed=0)
    data = env.rollout(5, policy=lambda td: td.set("action", torch.zeros(3, dtype=torch.long)))
    assert not data["next", "done"][:, :4].any()
    assert data["next", "truncated"][:, 4].all() and not data["next", "terminated"].any()
    assert data["next", "elapsed_steps"][:, -1].tolist() == [5, 5, 5]


def test_partial_reset_only_touches_selected_rows():
    env = make_env("dungeon_quest", batch_size=[4], seed=0)
    td = env.reset()
    for _ in range(3):
        td["action"] = torch.tensor([RIGHT, DOWN, RIGHT, DOWN])
        td = step_mdp(env.step(td))
    before = td.clone()
    td["_reset"] = torch.tensor([[True], [False], [True], [False]])
    out = env.reset(td)
    start = int(env.dynamics.start)
    assert out["position"].tolist() == [start, int(before["position"][1]), start, int(before["position"][3])]
    assert out["elapsed_steps"].tolist() == [0, 3, 0, 3]


def test_seeded_random_starts_are_reproducible():
    a = make_env("officeworld", batch_size=[64], seed=3, random_start=True).reset()["position"]
    b = make_env("officeworld", batch_size=[64], seed=3, random_start=True).reset()["position"]
    c = make_env("officeworld", batch_size=[64], seed=4, random_start=True).reset()["position"]
    assert torch.equal(a, b) and not torch.equal(a, c)
    env = make_env("officeworld", batch_size=[64], seed=3, random_start=True)
    starts = env.reset()["position"]
    assert env.layout.symbols.keys().isdisjoint({tuple(rc) for rc in env.cell_to_rowcol(starts).tolist()})


def test_one_hot_actions_match_index_actions():
    env_i = make_env("officeworld", batch_size=[4])
    env_o = make_env("officeworld", batch_size=[4], action_one_hot=True)
    actions = torch.tensor([UP, DOWN, LEFT, RIGHT])
    td_i, td_o = env_i.reset(), env_o.reset()
    td_i["action"] = actions
    td_o["action"] = torch.nn.functional.one_hot(actions, 4)
    assert torch.equal(env_i.step(td_i)["next", "position"], env_o.step(td_o)["next", "position"])


@settings(max_examples=40, deadline=None)
@given(name=st.sampled_from(GRID_NAMES), role=st.sampled_from(["student", "teacher"]),
       actions=st.lists(st.integers(0, 3), min_size=1, max_size=40))
def test_property_positions_stay_free_and_labels_mark_entries(name, role, actions):
    env = make_env(name, role=role, time_limit=1000)
    free = env.free_cells
    symbol = torch.zeros(env.num_cells, dtype=torch.long)
    for (r, c), s in env.layout.symbols.items():
        symbol[r * env.grid_shape[1] + c] = env.alphabet.index(s)
    td = env.reset()
    dfa = env.task_dfa()
    q = torch.zeros(1, dtype=torch.long)
    for t, a in enumerate(actions, start=1):
        prev = td["position"].clone()
        td["action"] = torch.tensor([a])
        stepped = env.step(td)
        nxt = stepped["next"]
        pos, label = nxt["position"], nxt["label"]
        assert bool(free[pos]), "the agent stands on a blocked cell"
        assert int(pos) == int(env.next_position(prev, torch.tensor([a])))
        expected = int(symbol[pos]) if int(pos) != int(prev) else 0  # an event only on entering
        assert int(label) == expected
        assert int(nxt["elapsed_steps"]) == t
        q = dfa.step(q, label)
        assert float(nxt["reward"]) == float(bool(dfa.accepting[q]))
        if nxt["done"].any():
            break
        td = step_mdp(stepped)


# ---------------------------------------------------------------------------- optimal lengths
def test_optimal_length_matches_hand_count_dungeon_teacher():
    # @...K   shield first: down 2 to S (2,0); to the key (0,4): right 2, up 2 around the
    # .#...   obstacle (1,1), right 2 = 6; chest (2,3): down 2, left 1 = 3; dragon (4,4):
    # S..C.   right 1, down 2 = 3. Total 2 + 6 + 3 + 3 = 14 (key first costs 4+3+3+6 = 16).
    # ..#..
    # ....D
    env = make_env("dungeon_quest", role="teacher")
    assert env.optimal_episode_length() == 14


def test_optimal_length_matches_hand_count_officeworld():
    # coffee (3,6): (2,1)→(2,2)→(1,2)→(1,3)→(0,3)→(0,4)→(0,5)→(1,5)→(1,6) door→(1,7)→(2,7)
    # →(3,7)→(3,6) = 12; mail (7,4): →(4,6)→(5,6)→(5,7)→(6,7) door→(6,6)→(7,6)→(7,5) door
    # →(7,4) = 8; office (4,4): →(7,5)→(7,6)→(6,6)→(6,7)→(5,7)→(5,6)→(4,6)→(4,5)→(4,4) = 9.
    # 12 + 8 + 9 = 29 (the coffee at (8,2) needs the x = 10 doors: 35).
    assert make_env("officeworld").optimal_episode_length() == 29


@pytest.mark.parametrize("name", GRID_NAMES)
@pytest.mark.parametrize("role", ["student", "teacher"])
def test_optimal_plan_replays_to_success(name, role):
    env = make_env(name, role=role)
    plan = env.optimal_actions()
    assert len(plan) == env.optimal_episode_length() < env.time_limit
    steps = walk(env, plan)
    assert steps[-1]["success"].all() and not any(s["done"].any() for s in steps[:-1])


# ---------------------------------------------------------------------------- ground-truth DFAs
@pytest.mark.parametrize("name", ENV_NAMES)
def test_dfa_is_canonical_minimal_and_matches_the_task_table(name):
    env = make_env(name)
    dfa = env.task_dfa()
    assert dfa.alphabet == env.alphabet
    assert torch.equal(dfa.delta[:, 0], torch.arange(dfa.num_states))  # "none" self-loops
    assert dfa == dfa.canonical() and dfa.minimize().num_states == dfa.num_states
    assert dfa.equivalent(env.dynamics.task.as_dfa()) is None
    for q in torch.nonzero(dfa.dead | dfa.accepting).flatten().tolist():
        assert (dfa.delta[q] == q).all()  # terminal states are absorbing


def _expert(env: GridEnv) -> torch.Tensor:
    """Greedy action [cell, task_state] of the product shortest-path policy (test-only)."""
    dyn = env.dynamics
    task = dyn.task
    nxt, lab = dyn.next_cell.cpu(), dyn.move_label.cpu()
    succ_q = task.next_state[:, lab]  # [Q, C, 4]
    dist = torch.full((env.num_cells, task.num_states), float("inf"))
    dist[:, task.success] = 0.0
    for _ in range(env.num_cells * task.num_states):
        cand = 1 + dist[nxt.unsqueeze(0).expand_as(succ_q), succ_q]  # [Q, C, 4]
        new = torch.minimum(dist, cand.min(-1).values.T)
        new[:, task.success] = 0.0
        new[:, task.failure] = float("inf")
        if torch.equal(new, dist):
            break
        dist = new
    return cand.argmin(-1).T  # [C, Q]


def _check_dfa_against_rollouts(env, policy, steps):
    """Run ``steps`` batched steps; at every step the DFA on the episode's label prefix must
    give ACCEPT exactly on success, DEAD exactly on failure, NEUTRAL otherwise."""
    dfa = env.task_dfa()
    delta, outputs = dfa.delta, dfa.outputs
    q = torch.zeros(env.batch_size, dtype=torch.long)
    counts = {"success": 0, "failure": 0, "timeout": 0}
    td = env.reset()
    for _ in range(steps):
        td = policy(td)
        td, td_next = env.step_and_maybe_reset(td)
        nxt = td["next"]
        q = delta[q, nxt["label"]]
        out = outputs[q]
        success = nxt["success"].squeeze(-1)
        failure = nxt["terminated"].squeeze(-1) & ~success
        truncated = nxt["truncated"].squeeze(-1)
        assert torch.equal(out == Output.ACCEPT, success)
        assert torch.equal(out == Output.DEAD, failure)
        assert torch.equal(nxt["reward"].squeeze(-1), success.float())
        counts["success"] += int(success.sum())
        counts["failure"] += int(failure.sum())
        counts["timeout"] += int(truncated.sum())
        q = torch.where(nxt["done"].squeeze(-1), 0, q)
        td = td_next
    return counts


@pytest.mark.parametrize("name", GRID_NAMES)
@pytest.mark.parametrize("role", ["student", "teacher"])
def test_dfa_accepts_exactly_the_successful_episodes(name, role):
    torch.manual_seed(0)
    n = 512
    env = make_env(name, role=role, batch_size=[n], seed=0, random_start=True)
    expert = _expert(env)
    # per-row exploration rate: from pure random walks to near-expert episodes
    eps = torch.linspace(0.05, 1.0, n)

    def policy(td):
        greedy = expert[td["position"], td["task_state"]]
        rand = torch.randint(0, 4, (n,))
        return td.set("action", torch.where(torch.rand(n) < eps, rand, greedy))

    counts = _check_dfa_against_rollouts(env, policy, steps=3 * env.time_limit)
    assert sum(counts.values()) >= 1000
    assert counts["success"] >= 50 and counts["timeout"] >= 10
    if env.task_dfa().dead.any():
        assert counts["failure"] >= 50


# ---------------------------------------------------------------------------- bad input
def test_unknown_name_lists_valid_names():
    with pytest.raises(ValueError, match="valid names: dungeon_quest, dungeon_quest_continuous"):
        make_env("minecraft")
    with pytest.raises(TypeError, match="env name must be a str"):
        make_env(3)


@pytest.mark.parametrize("batch_size,error", [("8", TypeError), (2.5, TypeError), ([2.0], TypeError),
                                              (True, TypeError), (0, ValueError), ([-1], ValueError)])
def test_bad_batch_size(batch_size, error):
    with pytest.raises(error, match="batch_size"):
        make_env("officeworld", batch_size=batch_size)


def test_bad_role_and_time_limit():
    with pytest.raises(ValueError, match="role must be 'student' or 'teacher'"):
        make_env("officeworld", role="boss")
    with pytest.raises(ValueError, match="time_limit must be >= 1"):
        make_env("officeworld", time_limit=0)
    with pytest.raises(TypeError, match="time_limit must be an int"):
        make_env("officeworld", time_limit=10.0)


@pytest.mark.parametrize("action,error,match", [
    (torch.tensor([4, 0]), ValueError, r"lie in \[0, 3\]"),
    (torch.tensor([-1, 0]), ValueError, r"lie in \[0, 3\]"),
    (torch.tensor([0.0, 1.0]), TypeError, "integer tensor"),
    (torch.zeros(2, 3, dtype=torch.long), ValueError, "shape"),
])
def test_bad_action(action, error, match):
    env = make_env("officeworld", batch_size=[2])
    with pytest.raises(error, match=match):
        env.step(env.reset().set("action", action))


def test_render_rgb_and_text():
    env = make_env("officeworld", batch_size=[2])
    td = env.reset()
    img = env.render(td, index=1)
    assert img.shape == (9 * 32, 12 * 32, 3) and img.dtype.name == "uint8"
    text = env.render(td, mode="text")
    assert text.count("A") == 1 and "g" in text and "|" in text
    with pytest.raises(ValueError, match="render mode"):
        env.render(mode="human")


@pytest.mark.parametrize("module", [
    "torchrl_automaton.envs", "torchrl_automaton.envs.task", "torchrl_automaton.envs.grid",
    "torchrl_automaton.envs.continuous", "torchrl_automaton.envs.registry", "torchrl_automaton.envs.gym",
    "torchrl_automaton.envs.render", "torchrl_automaton.envs.dungeon_quest", "torchrl_automaton.envs.blind_craftsman",
    "torchrl_automaton.envs.officeworld", "torchrl_automaton.envs.building_bridge",
])
def test_docstring_examples_run(module):
    import doctest
    import importlib

    result = doctest.testmod(importlib.import_module(module), optionflags=doctest.ELLIPSIS)
    assert result.attempted > 0 and result.failed == 0


def test_partial_step_mask_is_refused():
    env = make_env("officeworld", batch_size=[2])
    td = env.reset().set("action", torch.tensor([0, 1]))
    td["_step"] = torch.tensor([True, False])
    with pytest.raises(ValueError, match="partial steps"):
        env.step(td)
