"""Seeds as a batch: the per-seed throughput of K seeds in one loop against K runs one after
the other.

    python benchmarks/seed_batch.py [--seeds 1 4 10] [--frames 30000] [--steps 300]

Rows, with one torch thread:

* ``qlearning``: the tabular student of Dungeon Quest (10×10 ⊗ DFA, 16 envs, 64 frames per
  collection, one table update per collected batch: ``batch_size=64``), and
  ``qlearning (online)``: ``batch_size=1``. "one after the other" is K calls of
  ``trainers.train``; "batch" is one ``trainers.train_seeds`` (whose seeds' results equal those
  calls', bit for bit: ``tests/test_seed_batch.py``; the script checks it too).
* ``dqn gradient step``: DQN's update (double DQN, MLP 128×128 over observation ⊕ one-hot ω,
  batch 128, Adam) of K networks: K separate steps against one step of the K networks
  stacked (``torch.func.stack_module_state`` + ``vmap`` of the loss's gradient). This is the
  compute a DQN seed batch would share; the env part of a DQN run is the tabular one's.

``gain`` is the per-seed speed-up: (time of K one after the other) / (time of the batch).
"""

from __future__ import annotations

import argparse
import copy
import dataclasses
import time

import torch
from torch import nn
from torch.func import functional_call, grad, stack_module_state, vmap

from torchrl_automaton.envs import make_env
from torchrl_automaton.trainers import QLearningConfig, build_agent, make_agent_env, train, train_seeds


def _tabular(frames: int, seeds: int, batch_size: int) -> tuple[float, float]:
    cfg = QLearningConfig(target_update="none", replay=False, batch_size=batch_size, lr=0.5, total_frames=frames,
                          frames_per_batch=64, num_envs=16, eval_episodes=16, eval_every=frames // 10,
                          eps_frames=frames // 2)
    dfa = make_env("dungeon_quest").task_dfa()

    def env_fn(n: int, seed: int):
        return make_agent_env(make_env("dungeon_quest", batch_size=[n], seed=seed), cfg, dfa, step_cost=0.01)

    def agents():
        built = []
        for seed in range(seeds):
            torch.manual_seed(seed)
            built.append(build_agent(env_fn(cfg.num_envs, seed), dataclasses.replace(cfg, seed=seed)))
        return built

    alone = agents()
    start = time.perf_counter()
    singles = [train(env_fn, dataclasses.replace(cfg, seed=seed), agent=agent) for seed, agent in enumerate(alone)]
    one_by_one = time.perf_counter() - start
    together = agents()
    start = time.perf_counter()
    batch = train_seeds(env_fn, cfg, list(range(seeds)), together)
    batched = time.perf_counter() - start
    if any(a.metrics != b.metrics for a, b in zip(singles, batch)):
        raise AssertionError("a seed of the batch differs from its single run")
    return one_by_one, batched


class _QNet(nn.Module):
    def __init__(self, inputs: int, actions: int) -> None:
        super().__init__()
        self.mlp = nn.Sequential(nn.Linear(inputs, 128), nn.ReLU(), nn.Linear(128, 128), nn.ReLU(),
                                 nn.Linear(128, actions))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.mlp(x)


def _double_dqn_loss(params, target_params, net, batch, gamma=0.99):
    obs, action, reward, next_obs, done = batch
    q = functional_call(net, params, (obs,)).gather(-1, action.unsqueeze(-1)).squeeze(-1)
    with torch.no_grad():
        best = functional_call(net, params, (next_obs,)).argmax(-1, keepdim=True)
        bootstrap = functional_call(net, target_params, (next_obs,)).gather(-1, best).squeeze(-1)
        target = reward + gamma * (1.0 - done) * bootstrap
    return (q - target).pow(2).mean()


def _dqn(steps: int, seeds: int) -> tuple[float, float]:
    inputs, actions, batch = 100 + 8, 4, 128  # Dungeon Quest's one-hot cell ⊕ ω
    generator = torch.Generator().manual_seed(0)

    def sample(k: int):
        shape = (k, batch) if k else (batch,)
        return (torch.rand(*shape, inputs, generator=generator), torch.randint(actions, shape, generator=generator),
                torch.rand(shape, generator=generator), torch.rand(*shape, inputs, generator=generator),
                (torch.rand(shape, generator=generator) < 0.05).float())

    nets = [_QNet(inputs, actions) for _ in range(seeds)]
    targets = [copy.deepcopy(n) for n in nets]
    optimizers = [torch.optim.Adam(n.parameters(), lr=5e-4) for n in nets]
    data = [sample(0) for _ in range(seeds)]
    start = time.perf_counter()
    for _ in range(steps):
        for net, target, optimizer, b in zip(nets, targets, optimizers, data):
            loss = _double_dqn_loss(dict(net.named_parameters()), dict(target.named_parameters()), net, b)
            optimizer.zero_grad(set_to_none=True)
            loss.backward()
            optimizer.step()
    one_by_one = time.perf_counter() - start

    params, _ = stack_module_state(nets)
    target_params, _ = stack_module_state(targets)
    params = {k: v.detach().requires_grad_(True) for k, v in params.items()}
    target_params = {k: v.detach() for k, v in target_params.items()}
    optimizer = torch.optim.Adam(params.values(), lr=5e-4)  # elementwise: K independent Adams
    base = copy.deepcopy(nets[0]).to("meta")
    per_seed_grad = vmap(grad(lambda p, t, b: _double_dqn_loss(p, t, base, b)))
    stacked = sample(seeds)
    start = time.perf_counter()
    for _ in range(steps):
        grads = per_seed_grad(params, target_params, stacked)
        for name, value in params.items():
            value.grad = grads[name]
        optimizer.step()
    batched = time.perf_counter() - start
    return one_by_one, batched


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, nargs="+", default=[1, 4, 10])
    parser.add_argument("--frames", type=int, default=30_000)
    parser.add_argument("--steps", type=int, default=300)
    args = parser.parse_args()
    torch.set_num_threads(1)
    print("| row | seeds K | one after the other (s) | batch (s) | all seeds: one after the other | all seeds: batch "
          "| gain |")
    print("|---|---:|---:|---:|---:|---:|---:|")
    rows = [("qlearning (batch 64)", "frames/s", lambda k: _tabular(args.frames, k, 64), args.frames),
            ("qlearning (online, batch 1)", "frames/s", lambda k: _tabular(args.frames // 5, k, 1), args.frames // 5),
            ("dqn gradient step", "steps/s", lambda k: _dqn(args.steps, k), args.steps)]
    for name, unit, bench, work in rows:
        for k in args.seeds:
            one_by_one, batched = bench(k)
            print(f"| {name} | {k} | {one_by_one:.2f} | {batched:.2f} | {k * work / one_by_one:,.0f} {unit} | "
                  f"{k * work / batched:,.0f} {unit} | **{one_by_one / batched:.2f}×** |", flush=True)


if __name__ == "__main__":
    main()
