"""Seeds as a batch: K seeds of one tabular configuration in one loop give each seed's single
run, bit for bit (``train_seeds``, ``run_seeds``), and what cannot share a batch is refused or
runs one seed after the other."""

from __future__ import annotations

import dataclasses
import json

import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st
from torchrl.envs import TransformedEnv
from train_helpers import TINY, compose

from torchrl_automaton.envs import make_env
from torchrl_automaton.objectives import AutomatonQ, DistillationDQNLoss
from torchrl_automaton.pipeline import Student, run, run_seeds, seed_dir, stages
from torchrl_automaton.pipeline.config import check
from torchrl_automaton.trainers import (
    QLearningConfig,
    build_agent,
    evaluate,
    evaluate_blocks,
    make_agent_env,
    train,
    train_seeds,
)
from torchrl_automaton.trainers.algorithms.qlearning import TableExplorationPolicy
from torchrl_automaton.transforms import SeedBlock

DFA = make_env("dungeon_quest").task_dfa()


def _cfg(**changes) -> QLearningConfig:
    base = dict(target_update="none", replay=False, batch_size=64, lr=0.5, total_frames=1536, frames_per_batch=64,
                num_envs=16, eval_episodes=2, eval_every=512, eps_frames=1000)
    return QLearningConfig(**{**base, **changes})


def _env_fn(cfg, **options):
    def env_fn(n, seed):
        return make_agent_env(make_env("dungeon_quest", role="teacher", batch_size=[n], seed=seed, **options), cfg,
                              DFA, step_cost=0.01)
    return env_fn


def _teacher(seed):
    """A teacher's automaton-level table, a different one per seed (some pairs never seen)."""
    generator = torch.Generator().manual_seed(seed)
    shape = (DFA.num_states, DFA.alphabet_size)
    counts = torch.randint(0, 3, shape, generator=generator)
    return AutomatonQ(torch.rand(shape, generator=generator) * (counts > 0), counts)


def _agents(cfg, seeds, start=None):
    agents = []
    for seed in seeds:
        torch.manual_seed(seed)
        distill = {"loss_cls": DistillationDQNLoss, "loss_kwargs": {"automaton_q": _teacher(seed), "rho": 0.9}} \
            if cfg.baseline == "distill" else {}
        agent = build_agent(_env_fn(cfg)(cfg.num_envs, seed), dataclasses.replace(cfg, seed=seed), **distill)
        if start is not None:  # a start from a teacher: any table, one per seed
            with torch.no_grad():
                agent.table.table.copy_(torch.rand(agent.table.table.shape, generator=start.manual_seed(seed)))
        agents.append(agent)
    return agents


@pytest.mark.parametrize("changes, started", [
    ({}, False),                                           # one update per collected batch
    ({"batch_size": 1, "total_frames": 640}, False),       # online: 64 updates per batch, each of K rows
    ({"baseline": "crm", "batch_size": 16}, False),        # counterfactual rows, chunks of 16 real steps
    ({"batch_size": 32}, True),                            # started from a (teacher's) table
    ({"baseline": "distill", "batch_size": 16}, True),     # the paper's: each seed's Q_avg blend and η
    ({"batch_size": 48, "utd": 2}, False),                 # a short last chunk, two passes per batch
])
def test_each_seed_of_a_batch_is_its_single_run_bit_for_bit(changes, started):
    cfg = _cfg(**changes)
    seeds = [3, 0, 7]
    start = torch.Generator() if started else None
    singles = []
    for seed, agent in zip(seeds, _agents(cfg, seeds, start)):
        singles.append(train(_env_fn(cfg), dataclasses.replace(cfg, seed=seed), agent=agent))
    batch = train_seeds(_env_fn(cfg), cfg, seeds, _agents(cfg, seeds, start))
    for single, batched in zip(singles, batch):
        assert batched.metrics == single.metrics
        assert batched.frames == single.frames and batched.grad_steps == single.grad_steps
        assert torch.equal(batched.agent.table.table, single.agent.table.table)
        assert torch.equal(batched.agent.exploration.eps, single.agent.exploration.eps)
        for (name, mine), (_, theirs) in zip(batched.agent.loss.state_dict().items(),
                                             single.agent.loss.state_dict().items()):
            assert torch.equal(mine, theirs), name  # the table, and the distillation's η
    # the seeds learned different tables: a batch that mixed them up would not pass the check above
    assert not torch.equal(batch[0].agent.table.table, batch[1].agent.table.table)


def test_a_batch_refuses_what_its_seeds_would_share():
    seeds = [0, 1]
    cfg = _cfg()
    with pytest.raises(ValueError, match="draws no random numbers"):
        train_seeds(_env_fn(cfg, random_start=True), cfg, seeds, _agents(cfg, seeds))
    replay = _cfg(replay=True)
    with pytest.raises(ValueError, match="replay=true"):
        train_seeds(_env_fn(replay), replay, seeds, _agents(replay, seeds))
    rho = [_agents(_cfg(baseline="distill"), [0])[0], _agents(_cfg(baseline="distill"), [1])[0]]
    rho[1].loss.value_estimator.rho.fill_(0.5)
    with pytest.raises(ValueError, match="share ρ"):
        train_seeds(_env_fn(_cfg(baseline="distill")), _cfg(baseline="distill"), seeds, rho)
    eager = _agents(cfg, seeds)
    eager[1].exploration.eps_init.fill_(0.5)  # e.g. a transfer_epsilon given to the agent, not to cfg
    with pytest.raises(ValueError, match="other hyperparameters"):
        train_seeds(_env_fn(cfg), cfg, seeds, eager)
    with pytest.raises(ValueError, match="distinct"):
        train_seeds(_env_fn(cfg), cfg, [1, 1], _agents(cfg, [1, 1]))
    with pytest.raises(ValueError, match="one agent per seed"):
        train_seeds(_env_fn(cfg), cfg, seeds, _agents(cfg, [0]))


def test_seed_block_marks_each_rows_seed():
    env = TransformedEnv(make_env("dungeon_quest", batch_size=[6]), SeedBlock(3))
    assert env.reset()["seed_block"].tolist() == [0, 0, 1, 1, 2, 2]
    assert env.rollout(2)["next", "seed_block"][:, -1].tolist() == [0, 0, 1, 1, 2, 2]
    with pytest.raises(ValueError, match="batch size"):
        TransformedEnv(make_env("dungeon_quest", batch_size=[4]), SeedBlock(3)).observation_spec
    with pytest.raises(ValueError, match="positive int"):
        SeedBlock(0)


@settings(max_examples=25, deadline=None)
@given(seeds=st.lists(st.integers(0, 2**31), min_size=1, max_size=3, unique=True), rows=st.integers(1, 5),
       eps=st.floats(0.0, 1.0))
def test_each_blocks_generator_draws_what_its_single_run_draws_from_the_global_one(seeds, rows, eps):
    cfg = _cfg(num_envs=rows, frames_per_batch=4 * rows)
    agent = build_agent(_env_fn(cfg)(rows, 0), cfg)
    agent.exploration.eps.fill_(eps)
    singles = []
    for seed in seeds:
        torch.manual_seed(seed)
        singles.append(agent.exploration_policy(_env_fn(cfg)(rows, 0).reset())["action"])
    blocks = TableExplorationPolicy(agent.policy[0], agent.exploration,
                                    [torch.Generator().manual_seed(seed) for seed in seeds])
    assert torch.equal(blocks(_env_fn(cfg)(rows * len(seeds), 0).reset())["action"], torch.cat(singles))


def test_evaluate_blocks_is_evaluate_on_each_block():
    cfg = _cfg()
    agent = build_agent(_env_fn(cfg)(4, 0), cfg)
    with torch.no_grad():
        agent.table.table.copy_(torch.rand(agent.table.table.shape, generator=torch.Generator().manual_seed(1)))
    # three blocks that act differently: their own tables
    keys = ("seed_block", *agent.in_keys)
    env = TransformedEnv(_env_fn(cfg)(6, 0), SeedBlock(3))
    from torchrl_automaton.trainers.builders import check_keys
    from torchrl_automaton.trainers.registry import algorithm

    batch = algorithm("qlearning").build(env, cfg, keys, check_keys(env, keys, cfg.baseline), env.action_spec_unbatched,
                                         None, None)
    tables = [torch.rand(agent.table.table.shape, generator=torch.Generator().manual_seed(k)) for k in range(3)]
    with torch.no_grad():
        for k, table in enumerate(tables):
            batch.table.table[k].copy_(table)
    rows = evaluate_blocks(env, batch.policy, 3)
    for k, table in enumerate(tables):
        with torch.no_grad():
            agent.table.table.copy_(table)
        assert rows[k] == evaluate(_env_fn(cfg)(2, 0), agent.policy)
    with pytest.raises(ValueError, match="dividing"):
        evaluate_blocks(env, batch.policy, 4)


def _summary(path):
    data = json.loads((path / "summary.json").read_text())
    data.pop("code")
    return data


@pytest.mark.parametrize("overrides, batched", [
    (("distill=false",), True),
    (("distill=true", "transfer=paper"), True),    # the paper's: each seed's Q_avg blend, η and table init
    (("distill=true", "transfer=advice"), False),  # each seed's teacher in its env's reward: one after the other
])
def test_run_seeds_writes_each_seeds_run(tmp_path, capsys, overrides, batched):
    cfg = compose(*TINY, *overrides, "logger=none", "seeds=[0,1]")
    summaries = run_seeds(cfg, tmp_path / "batch")
    printed = capsys.readouterr().out
    assert ("one seed batch" in printed) == batched
    for seed, summary in zip((0, 1), summaries):
        single = run(compose(*TINY, *overrides, "logger=none", f"seed={seed}"), tmp_path / f"single{seed}")
        assert summary == single | {"code": summary["code"]}
        assert _summary(seed_dir(tmp_path / "batch", seed)) == _summary(tmp_path / f"single{seed}")
        timings = json.loads((seed_dir(tmp_path / "batch", seed) / "timings.json").read_text())
        assert timings.get("student_seed_batch") == (2 if batched else None)


def test_run_seeds_skips_a_finished_seed_and_the_config_is_checked(tmp_path, capsys):
    cfg = compose(*TINY, "distill=false", "logger=none", "skip_done=true", "seeds=[0,1]")
    run_seeds(cfg, tmp_path)
    capsys.readouterr()
    (seed_dir(tmp_path, 1) / "summary.json").unlink()
    run_seeds(cfg, tmp_path)
    printed = capsys.readouterr().out
    assert f"skip_done: {seed_dir(tmp_path, 0)}" in printed and f"skip_done: {seed_dir(tmp_path, 1)}" not in printed
    with pytest.raises(ValueError, match="distinct ints"):
        check(compose(*TINY, "seeds=[0,0]"))
    with pytest.raises(ValueError, match="seed= and seeds="):
        check(compose(*TINY, "seeds=[0,1]", "seed=3"), overrides=["seeds=[0,1]", "seed=3"])
    with pytest.raises(ValueError, match="run_seeds"):
        run(compose(*TINY, "seeds=[0,1]"), tmp_path / "x")


@pytest.mark.parametrize("overrides, why", [
    (("seeds=[0]",), "a single seed"),
    (("algo=dqn",), "algo=dqn is not tabular"),
    (("env.random_start=true",), "env.random_start=true"),
    (("distill=true", "transfer=advice"), "transfer=advice"),
    (("distill=true", "loop=rounds"), "loop.mode=rounds"),
    (("env.eval_random_starts=4",), "env.eval_random_starts>0"),
    (("distill=true",), None),
])
def test_what_cannot_share_a_seed_batch(overrides, why):
    cfg = compose(*TINY, *overrides)
    requests = [stages.StudentRequest(cfg, DFA) for _ in range(1 if "seeds=[0]" in overrides else 2)]
    found = stages._batch_refusal(requests)
    assert found is None if why is None else why in found


def test_a_batch_writes_each_seeds_files_and_drops_a_stale_checkpoint(tmp_path):
    stale = seed_dir(tmp_path / "batch", 1) / "student_checkpoint.pt"
    stale.parent.mkdir(parents=True)
    stale.write_bytes(b"an earlier run's checkpoint")
    # refused for that seed (the others run: run_seeds' rule for a seed that fails before its student)
    with pytest.raises(RuntimeError, match=r"seed1 holds another run.s artifacts \(student_checkpoint\.pt; "):
        run_seeds(compose(*TINY, "distill=false", "logger=none", "seeds=[0,1]"), tmp_path / "batch")
    run_seeds(compose(*TINY, "distill=false", "logger=none", "seeds=[0,1]", "overwrite=true"), tmp_path / "batch")
    assert not stale.exists()  # a later resume=true must not restore it
    run(compose(*TINY, "distill=false", "logger=none", "seed=1"), tmp_path / "single")
    mine, theirs = seed_dir(tmp_path / "batch", 1), tmp_path / "single"
    assert (mine / "student_metrics.csv").read_bytes() == (theirs / "student_metrics.csv").read_bytes()
    batch, single = Student.load(mine), Student.load(theirs)
    assert batch.config == single.config and batch.loss.keys() == single.loss.keys()
    assert all(torch.equal(batch.loss[k], single.loss[k]) for k in batch.loss)
