"""AutomatonTransform over the project's benchmark envs (``torchrl_automaton.envs``)."""

from __future__ import annotations

import pytest
import torch
from torchrl.envs import Compose, SerialEnv, TransformedEnv
from torchrl.envs.utils import check_env_specs

import torchrl_automaton.envs as envs
from torchrl_automaton.transforms import AutomatonTransform, ProductReward

ROLES = ("student", "teacher")


@pytest.mark.parametrize("role", ROLES)
@pytest.mark.parametrize("name", envs.ENV_NAMES)
def test_check_env_specs_over_every_benchmark_env(name, role):
    base = envs.make_env(name, role=role, batch_size=[4], seed=0)
    dfa = base.task_dfa()
    env = TransformedEnv(base, Compose(AutomatonTransform(dfa, onehot=True), ProductReward(dfa, 0.99)))
    check_env_specs(env)


def test_check_env_specs_under_serial_env():
    dfa = envs.make_env("officeworld", batch_size=[1]).task_dfa()
    inside = SerialEnv(2, lambda: TransformedEnv(envs.make_env("officeworld", batch_size=[2]),
                                                 Compose(AutomatonTransform(dfa), ProductReward(dfa, 0.99))))
    outside = TransformedEnv(SerialEnv(2, lambda: envs.make_env("officeworld", batch_size=[2])),
                             Compose(AutomatonTransform(dfa), ProductReward(dfa, 0.99)))
    for env in (inside, outside):
        check_env_specs(env)
        env.close()


@pytest.mark.parametrize("name", envs.ENV_NAMES)
def test_ground_truth_dfa_agrees_with_the_env(name):
    # The env's own success/failure is what the ground-truth automaton says about the labels.
    base = envs.make_env(name, role="teacher", batch_size=[64], seed=1)
    dfa = base.task_dfa()
    env = TransformedEnv(base, AutomatonTransform(dfa, terminate=False))
    torch.manual_seed(1)
    rollout = env.rollout(60, break_when_any_done=False)
    omega = rollout["next", "automaton_state"]
    success = rollout["next", "success"].squeeze(-1)
    failure = rollout["next", "terminated"].squeeze(-1) & ~success
    assert torch.equal(dfa.accepting[omega], success)
    assert torch.equal(dfa.dead[omega], failure)
    assert (omega != 0).any()
