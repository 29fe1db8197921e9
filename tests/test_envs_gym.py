"""Gymnasium registrations: the gymnasium API, torchrl's GymEnv over them, shared dynamics."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import gymnasium
import numpy as np
import pytest
import torch
from gymnasium.utils.env_checker import check_env
from torchrl.envs import GymEnv
from torchrl.envs.utils import check_env_specs, step_mdp

from torchrl_automaton.envs import ENV_NAMES, GYM_IDS, GYM_NAMES, AutomatonGymEnv, gym_id, make_env, registered_envs
from torchrl_automaton.envs.officeworld import xy_to_cell

torch.set_num_threads(1)
ROOT = Path(__file__).resolve().parents[1]


def _fresh_python(code: str) -> subprocess.CompletedProcess:
    """``code`` in a new interpreter (nothing imported yet) that imports this checkout."""
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(ROOT), os.environ.get("PYTHONPATH", "")]))
    return subprocess.run([sys.executable, "-c", code], cwd=ROOT, env=env, capture_output=True, text=True,
                          timeout=120)


def test_every_env_and_role_is_registered():
    expected = {gym_id(n, r) for n in ENV_NAMES for r in ("student", "teacher")}
    assert set(GYM_IDS) == expected and len(expected) == 10
    assert "torchrl_automaton/OfficeWorld-v0" in gymnasium.registry
    assert "torchrl_automaton/OfficeWorldTeacher-v0" in gymnasium.registry
    with pytest.raises(ValueError, match="valid names"):
        gym_id("nope")
    with pytest.raises(ValueError, match="role must be 'student' or 'teacher'"):
        gym_id("officeworld", "expert")
    # one list of the domains: the registry's and the gymnasium ids'
    assert tuple(GYM_NAMES) == ENV_NAMES == registered_envs()[:len(ENV_NAMES)]


def test_gymnasium_make_with_the_module_prefix_imports_and_registers_the_package():
    # gymnasium imports "torchrl_automaton" (the package only), then looks the id up
    result = _fresh_python(
        "import gymnasium\n"
        "env = gymnasium.make('torchrl_automaton:torchrl_automaton/OfficeWorld-v0')\n"
        "obs, info = env.reset(seed=0)\n"
        "obs, reward, terminated, truncated, info = env.step(3)\n"
        "print(obs.shape, int(info['position']), terminated)")
    assert result.returncode == 0, result.stderr[-3000:]
    assert result.stdout.split() == ["(21,)", str(xy_to_cell(3, 1)), "False"]  # right, through the door


def test_import_torchrl_automaton_registers_the_ids_without_importing_torchrl():
    result = _fresh_python(
        "import sys, gymnasium, torchrl_automaton\n"
        "print(sorted(i for i in gymnasium.registry if i.startswith('torchrl_automaton/')))\n"
        "print('torchrl' in sys.modules)")
    assert result.returncode == 0, result.stderr[-3000:]
    ids, torchrl_imported = result.stdout.splitlines()
    assert ids == str(sorted(GYM_IDS)) and torchrl_imported == "False"
    automata = _fresh_python("import sys, torchrl_automaton.automata\nprint('torchrl' in sys.modules)")
    assert automata.returncode == 0 and automata.stdout.strip() == "False", automata.stderr[-3000:]


@pytest.mark.parametrize("env_id", GYM_IDS)
def test_gymnasium_env_checker(env_id):
    env = gymnasium.make(env_id)
    check_env(env.unwrapped, skip_render_check=True)
    obs, info = env.reset(seed=0)
    assert env.observation_space.contains(obs)
    assert isinstance(info["label"], np.int64) and info["label"] == 0


@pytest.mark.parametrize("env_id", GYM_IDS)
def test_torchrl_gymenv_check_env_specs(env_id):
    check_env_specs(GymEnv(env_id))


def test_torchrl_gymenv_reads_labels_from_info():
    env = GymEnv("torchrl_automaton/OfficeWorld-v0", categorical_action_encoding=True).auto_register_info_dict()
    check_env_specs(env)
    td = env.reset()
    td["action"] = torch.tensor(3)
    td = step_mdp(env.step(td))
    td["action"] = torch.tensor(3)
    nxt = env.step(td)["next"]  # (2,1) → (3,1) → the plant at (4,1)
    assert int(nxt["label"]) == make_env("officeworld").alphabet.index("plant")
    assert bool(nxt["terminated"])


@pytest.mark.parametrize("name", ENV_NAMES)
def test_gym_and_batched_env_run_the_same_dynamics(name):
    rng = np.random.default_rng(0)
    gym_env = gymnasium.make(gym_id(name), time_limit=60)
    env = make_env(name, time_limit=60)
    obs, info = gym_env.reset(seed=0)
    td = env.reset()
    for _ in range(200):
        action = rng.uniform(-1, 1, size=2).astype(np.float32) if name.endswith("continuous") else int(rng.integers(4))
        obs, reward, terminated, truncated, info = gym_env.step(action)
        td["action"] = torch.as_tensor(action).view(env.action_spec.shape)
        td = env.step(td)
        nxt = td["next"]
        np.testing.assert_allclose(obs, nxt["observation"][0].numpy(), atol=1e-6)
        assert info["label"] == int(nxt["label"]) and reward == float(nxt["reward"])
        assert (terminated, truncated) == (bool(nxt["terminated"]), bool(nxt["truncated"]))
        if terminated or truncated:
            obs, info = gym_env.reset()
            td = env.reset()
        else:
            td = step_mdp(td)


def test_time_limit_and_reset_required():
    env = gymnasium.make("torchrl_automaton/BuildingBridge-v0", time_limit=3)
    env.reset(seed=0)
    outcomes = [env.step(0)[2:4] for _ in range(3)]
    assert outcomes == [(False, False), (False, False), (False, True)]


def test_invalid_action_raises():
    env = gymnasium.make("torchrl_automaton/OfficeWorld-v0").unwrapped
    env.reset(seed=0)
    with pytest.raises(ValueError, match="not in the action space"):
        env.step(7)
    cont = gymnasium.make("torchrl_automaton/DungeonQuestContinuous-v0").unwrapped
    cont.reset(seed=0)
    with pytest.raises(ValueError, match="not in the action space"):
        cont.step(np.array([2.0, 0.0], dtype=np.float32))


def test_random_start_uses_the_reset_seed():
    env = gymnasium.make("torchrl_automaton/OfficeWorld-v0", random_start=True)
    starts = [env.reset(seed=s)[1]["position"] for s in (1, 1, 2, 3, 4)]
    assert starts[0] == starts[1] and len(set(starts)) > 2


@pytest.mark.parametrize("mode", ["rgb_array", "ansi"])
def test_render_modes(mode):
    env = gymnasium.make("torchrl_automaton/DungeonQuest-v0", render_mode=mode)
    env.reset(seed=0)
    env.step(1)
    frame = env.render()
    if mode == "rgb_array":
        assert frame.shape == (320, 320, 3)
    else:
        assert frame.splitlines()[1][0] == "A"  # moved down one row
    with pytest.raises(ValueError, match="render_mode"):
        AutomatonGymEnv("dungeon_quest", render_mode="bogus")


def test_ground_truth_helpers_on_gym_env():
    env = gymnasium.make("torchrl_automaton/OfficeWorld-v0").unwrapped
    assert env.alphabet[0] == "none" and env.optimal_episode_length() == 29
    assert env.task_dfa().num_states == 5
