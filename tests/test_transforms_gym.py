"""Third-party gymnasium envs through GymEnv/GymWrapper: LabelingTransform + AutomatonTransform."""

from __future__ import annotations

import importlib.util
import re
import sys
from pathlib import Path

import gymnasium
import numpy as np
import pytest
import torch
from gymnasium import spaces
from torchrl.envs import Compose, GymEnv, GymWrapper, SerialEnv, TransformedEnv
from torchrl.envs.utils import check_env_specs

from torchrl_automaton.automata import DFA
from torchrl_automaton.transforms import AutomatonTransform, LabelingTransform, ProductReward

ROOT = Path(__file__).resolve().parents[1]


def load_example(name: str):
    """Import ``examples/<name>.py`` (not a package) so the tests exercise the documented code."""
    spec = importlib.util.spec_from_file_location(f"example_{name}", ROOT / "examples" / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module
    spec.loader.exec_module(module)
    return module


frozenlake = load_example("frozenlake_automaton")


# ------------------------------------------------------------------ FrozenLake (toy text)
def test_frozenlake_specs_alone_and_under_serial_env():
    check_env_specs(frozenlake.make_env())
    serial = SerialEnv(2, frozenlake.make_env)
    check_env_specs(serial)
    serial.close()


@pytest.mark.parametrize("path, final_state, last_reward, last_env_reward", [
    ("THROUGH_FLAG", 2, 1.0, 1.0),  # flag then goal: accept
    ("DIRECT", 3, -1.0, 1.0),  # the goal without the flag: FrozenLake pays, the task fails
    ([frozenlake.DOWN, frozenlake.RIGHT], 3, -1.0, 0.0),  # cell 4 → 5, a hole
])
def test_frozenlake_task_outcomes(path, final_state, last_reward, last_env_reward):
    actions = getattr(frozenlake, path) if isinstance(path, str) else path
    episode = frozenlake.make_env().rollout(len(actions), actions=actions)
    assert episode.shape == (len(actions),)
    assert int(episode["next", "automaton_state"][-1]) == final_state
    assert float(episode["next", "reward"][-1]) == last_reward
    assert float(episode["next", "env_reward"][-1]) == last_env_reward
    assert bool(episode["next", "terminated"][-1]) and not episode["next", "done"][:-1].any()


def test_frozenlake_offline_labelling_and_relabelling_equal_online():
    torch.manual_seed(0)
    env = frozenlake.make_env()
    env.set_seed(0)
    online = torch.cat([env.rollout(30, break_when_any_done=False) for _ in range(2)])
    stored = online.exclude("label", "label_region", "automaton_state", "env_reward",
                            ("next", "label"), ("next", "label_region"), ("next", "automaton_state"),
                            ("next", "reward"))
    stored["next", "reward"] = stored["next"].pop("env_reward")
    labelled = LabelingTransform(frozenlake.label_cells, frozenlake.ALPHABET, events=True)(stored)
    assert torch.equal(labelled["next", "label"], online["next", "label"])
    relabelled = frozenlake.task_transforms()(labelled)
    for key in (("next", "automaton_state"), ("next", "reward"), ("next", "done")):
        assert torch.equal(relabelled[key], online[key]), key


# ------------------------------------------------------------------ CliffWalking: reward-based label
def test_cliffwalking_label_from_the_reward():
    # Falling off the cliff sends the agent back to the start without ending the episode, so the
    # observation alone cannot tell; the reward (-100) can. Reading "reward" rules out events
    # mode (no reward at reset), and repeated falls are repeated events anyway.
    alphabet = ("none", "cliff", "goal")
    dfa = DFA.from_transitions(3, alphabet, {(0, 2): 1, (0, 1): 2}, accepting=[1], dead=[2])

    def label(observation, reward):
        return torch.where(reward.squeeze(-1) <= -100, 1, torch.where(observation.argmax(-1) == 47, 2, 0))

    env = TransformedEnv(GymEnv("CliffWalking-v1"), Compose(
        LabelingTransform(label, alphabet, in_keys=["observation", "reward"]),
        AutomatonTransform(dfa), ProductReward(dfa, 0.99)))
    check_env_specs(env)
    up, right, down = torch.eye(4, dtype=torch.long)[[0, 1, 2]]
    fall = env.rollout(3, actions=[right, up, right])
    assert fall["next", "label"].tolist() == [1] and fall["next", "automaton_state"].tolist() == [2]
    assert float(fall["next", "reward"][0]) == -1.0 and float(fall["next", "env_reward"][0]) == -100.0
    walk = env.rollout(13, actions=[up] + [right] * 11 + [down])
    assert walk["next", "automaton_state"][-1] == 1 and float(walk["next", "reward"][-1]) == 1.0


# ------------------------------------------------------------------ labels arriving one-hot
class SymbolEnv(gymnasium.Env):
    """Gymnasium env whose ``Dict`` observation carries a ``Discrete`` label (= the action)."""

    def __init__(self, num_symbols: int = 4) -> None:
        self.action_space = spaces.Discrete(num_symbols)
        self.observation_space = spaces.Dict({"observation": spaces.Box(-1, 1, (2,), np.float32),
                                              "label": spaces.Discrete(num_symbols)})

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        return {"observation": np.zeros(2, np.float32), "label": 0}, {}

    def step(self, action):
        return {"observation": np.zeros(2, np.float32), "label": int(action)}, 0.0, False, False, {}


def test_gym_discrete_label_arrives_one_hot_and_is_read_as_such():
    dfa = DFA.from_transitions(3, ("none", "a", "b"), {(0, 1): 1, (1, 2): 2}, accepting=[2])
    onehot = GymWrapper(SymbolEnv(3))
    assert onehot.observation_spec["label"].shape == (3,)  # GymEnv's one-hot encoding
    env = TransformedEnv(onehot, AutomatonTransform(dfa, terminate=False))
    check_env_specs(env)
    actions = torch.eye(3, dtype=torch.long)[[1, 0, 2, 1]]
    rollout = env.rollout(4, actions=list(actions))
    expected = dfa.run(torch.tensor([1, 0, 2, 1]), return_all=True)[1:]
    assert rollout["next", "automaton_state"].tolist() == expected.tolist()
    with pytest.raises(ValueError, match="one-hot over 3 symbols but the DFA alphabet has 4"):
        TransformedEnv(GymWrapper(SymbolEnv(3)), AutomatonTransform(DFA([[0] * 4], [False]))).observation_spec  # noqa: B018


# ------------------------------------------------------------------ LabelingTransform contract
def test_labeling_transform_validates_fn_output():
    def env(fn, **kw):
        return TransformedEnv(GymEnv("FrozenLake-v1"), LabelingTransform(fn, 3, **kw))
    with pytest.raises(ValueError, match="integer symbols"):
        env(lambda obs: obs.argmax(-1).float()).rollout(2)
    with pytest.raises(ValueError, match=r"expected \[0, 3\)"):
        env(lambda obs: obs.argmax(-1) + 5).rollout(2)
    with pytest.raises(ValueError, match=r"symbols in \[3, 3\], expected \[0, 3\)"):  # Σ itself is out
        env(lambda obs: torch.full_like(obs.argmax(-1), 3)).rollout(2)
    assert env(lambda obs: torch.full_like(obs.argmax(-1), 2)).rollout(2)["next", "label"].tolist() == [2, 2]
    with pytest.raises(ValueError, match="shape"):
        env(lambda obs: obs).rollout(2)
    with pytest.raises(ValueError, match="reads 'pixels'"):
        env(lambda obs: obs, in_keys=["pixels"]).rollout(2)
    with pytest.raises(TypeError, match="callable"):
        LabelingTransform("argmax", 3)
    with pytest.raises(TypeError, match="alphabet"):
        LabelingTransform(len, "abc")
    with pytest.raises(ValueError, match="at least one symbol"):
        LabelingTransform(len, ())


def test_labeling_events_emit_a_region_once():
    # Bumping into the top wall keeps the agent on the flag cell: the flag is one event.
    env = TransformedEnv(GymEnv("FrozenLake-v1", is_slippery=False),
                         LabelingTransform(frozenlake.label_cells, frozenlake.ALPHABET, events=True))
    check_env_specs(env)
    right, up = frozenlake.RIGHT, frozenlake.UP
    episode = env.rollout(5, actions=[right, right, right, up, up])
    assert episode["next", "label"].tolist() == [0, 0, 1, 0, 0]
    assert episode["next", "label_region"].tolist() == [0, 0, 1, 1, 1]
    plain = TransformedEnv(GymEnv("FrozenLake-v1", is_slippery=False),
                           LabelingTransform(frozenlake.label_cells, frozenlake.ALPHABET))
    assert plain.rollout(5, actions=[right, right, right, up, up])["next", "label"].tolist() == [0, 0, 1, 1, 1]


def test_labeling_reset_emits_no_event_even_in_a_labelled_region():
    # The start cell 0 is its own region: the reset writes label 0 (no step was taken) but keeps the
    # region, so standing still emits nothing and coming back to cell 0 emits its symbol once.
    def start_cell(obs):
        return (obs.argmax(-1) == 0).long()

    right, left = frozenlake.RIGHT, frozenlake.LEFT
    for events in (True, False):
        env = TransformedEnv(GymEnv("FrozenLake-v1", is_slippery=False),
                             LabelingTransform(start_cell, ("none", "start"), events=events))
        reset = env.reset()
        assert reset["label"].item() == 0
        episode = env.rollout(4, actions=[left, right, left, left])  # bump, leave, return, bump
        assert episode["label"][0].item() == 0
        if events:
            assert reset["label_region"].item() == 1
            assert episode["next", "label"].tolist() == [0, 0, 1, 0]
        else:
            assert episode["next", "label"].tolist() == [1, 0, 1, 1]


# ------------------------------------------------------------------ the documented recipe
def python_blocks(path: Path) -> list[str]:
    return re.findall(r"```python\n(.*?)```", path.read_text(), re.DOTALL) if path.exists() else []


@pytest.mark.parametrize("document", ["docs/transform.md", "README.md"])
def test_documented_recipe_runs_as_written(document):
    # The blocks of a page run in order in one namespace, as a reader would paste them.
    blocks = python_blocks(ROOT / document)
    if document == "README.md":
        recipe = [i for i, b in enumerate(blocks) if "AutomatonTransform(" in b]
        assert recipe, "README.md lost its AutomatonTransform recipe"
        blocks = blocks[recipe[0]:recipe[0] + 1]
    assert any("AutomatonTransform(" in b for b in blocks), f"{document} lost its recipe"
    namespace = {"__name__": "recipe"}
    for block in blocks:
        exec(compile(block, document, "exec"), namespace)  # noqa: S102  (running the docs is the test)


def test_frozenlake_example_runs(monkeypatch, capsys):
    # examples/doorkey/doorkey_env.py's script is run by tests/test_example_doorkey.py
    monkeypatch.setattr(sys, "argv", ["frozenlake_automaton", "--episodes", "2"])
    frozenlake.main()
    assert "relabelling reproduces the online automaton states and rewards: True" in capsys.readouterr().out
