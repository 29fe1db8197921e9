"""gym_labelled_env: thread count after close, the time limit applied, a factory env with a
history-tracking wrapper whose info entries the success function reads."""

from __future__ import annotations

import gymnasium
import pytest
import torch
import torchrl
from torchrl.envs.utils import check_env_specs

from torchrl_automaton.envs import check_env_protocol, gym_labelled_env

SYMBOLS = torch.zeros(16, dtype=torch.long)
SYMBOLS[2], SYMBOLS[15], SYMBOLS[[5, 7, 11, 12]] = 1, 2, 3  # a fuel cell, the goal, the holes
ALPHABET = ("none", "fuel", "goal", "hole")


def _frozen_lake(**kwargs):
    return gym_labelled_env("FrozenLake-v1", alphabet=ALPHABET, is_slippery=False,
                            label=lambda obs: SYMBOLS[obs.argmax(-1)], success=lambda reward: reward > 0,
                            position=lambda obs: obs.argmax(-1), num_positions=16, **kwargs)


def test_closing_a_gym_env_keeps_the_callers_thread_count(monkeypatch):
    # torchrl's BatchedEnvBase.close raises the threads back towards the count it saw at import
    monkeypatch.setattr(torchrl, "_THREAD_POOL_INIT", 4)
    before = torch.get_num_threads()
    try:
        torch.set_num_threads(1)
        env = _frozen_lake(batch_size=2, seed=0)
        env.rollout(3)
        env.close()
        assert torch.get_num_threads() == 1
    finally:
        torch.set_num_threads(before)


def test_a_time_limit_below_the_registrations_truncates_there():
    env = _frozen_lake(batch_size=1, seed=0, time_limit=5)
    assert env.time_limit == 5
    left = torch.zeros(1, dtype=torch.long)  # walking into the west wall: no episode end but the limit
    rollout = env.rollout(20, actions=[left] * 20, break_when_any_done=True)
    assert rollout.shape[-1] == 5 and bool(rollout["next", "truncated"][..., -1, 0])
    with pytest.raises(ValueError, match="time_limit=5 but max_episode_steps=7"):
        _frozen_lake(time_limit=5, max_episode_steps=7)


class FuelFirst(gymnasium.Wrapper):
    """FrozenLake where reaching the goal counts only after the fuel cell: history in info."""

    def reset(self, **kwargs):
        obs, info = self.env.reset(**kwargs)
        self.fuelled = False
        return obs, {**info, "delivered": False}

    def step(self, action):
        obs, reward, terminated, truncated, info = self.env.step(action)
        self.fuelled = self.fuelled or obs == 2
        return obs, reward, terminated, truncated, {**info, "delivered": bool(reward > 0 and self.fuelled)}


def test_a_factory_env_with_a_history_wrapper_feeds_success_through_info_keys():
    env = gym_labelled_env(lambda: FuelFirst(gymnasium.make("FrozenLake-v1", is_slippery=False, max_episode_steps=30)),
                           alphabet=ALPHABET, label=lambda obs: SYMBOLS[obs.argmax(-1)],
                           success=lambda delivered: delivered, success_keys=("delivered",),
                           info_keys={"delivered": torch.bool}, position=lambda obs: obs.argmax(-1),
                           num_positions=16, time_limit=30, batch_size=2, seed=0)
    check_env_specs(env)
    check_env_protocol(env)
    right, down = torch.tensor([2, 2]), torch.tensor([1, 1])
    # east to the fuel cell (2), down column 2, east to the goal (15): success
    fuelled = env.rollout(6, actions=[right, right, down, down, down, right])
    assert fuelled["next", "label"][0].tolist() == [0, 1, 0, 0, 0, 2]
    assert bool(fuelled["next", "success"][0, -1]) and fuelled["next", "success"][0, :-1].sum() == 0
    # down to row 3 then east to the goal, never fuelled: the gym reward is 1 but no success
    direct = env.rollout(6, actions=[down, down, right, down, right, right])
    assert float(direct["next", "reward"][0, -1]) == 1.0 and not bool(direct["next", "success"][0].any())
    env.close()


def test_factory_and_info_keys_are_checked():
    with pytest.raises(ValueError, match="pass time_limit"):
        gym_labelled_env(lambda: gymnasium.make("FrozenLake-v1").unwrapped, alphabet=ALPHABET,
                         label=lambda obs: SYMBOLS[obs.argmax(-1)], success=lambda reward: reward > 0)
    with pytest.raises(ValueError, match="give them to the factory"):
        gym_labelled_env(lambda: gymnasium.make("FrozenLake-v1"), alphabet=ALPHABET, time_limit=100,
                         label=lambda obs: SYMBOLS[obs.argmax(-1)], success=lambda reward: reward > 0,
                         is_slippery=False)
    with pytest.raises(TypeError, match="info_keys must map info names"):
        _frozen_lake(info_keys={"delivered": bool})
    with pytest.raises(ValueError, match=r"info_keys names \['fuel'\]"):
        _frozen_lake(info_keys={"fuel": torch.bool}).reset()  # read at the first reset
