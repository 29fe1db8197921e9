"""Is the planned teacher of ``transfer=lifted`` (φ_s the identity) fitted Q iteration on the dataset?

    python benchmarks/fqi_equivalence.py [--envs dungeon_quest officeworld ...] [--episodes 2000] [--seed 0]

For each env the script collects the dataset the default run collects, learns its DFA and its
surrogate (``pipeline.stages``), plans the teacher's table (``stages.plan_table``: value iteration
in the surrogate ⊗ DFA) and, independently, runs tabular fitted Q iteration over the dataset's own
transitions: each step relabelled through the student env's automaton and product reward
(``trainers.offline_transitions``) for every automaton state (CRM's counterfactuals,
``trainers.counterfactual_transitions``), ``Q ← mean over a pair's transitions of r + γ·(1 −
terminated)·max_a' Q(s', ω', a')`` from ``Q = 0`` until it moves by less than 1e-12. It prints, over
the (cell, ω, action) pairs the data holds, the largest |Q_FQI − Q_plan| on pairs whose successors
the data leaves from, and how many pairs lead into a product state the data never leaves (there
FQI keeps its initial 0 and the planner the value of staying put).
"""

from __future__ import annotations

import argparse
import time

import torch

from torchrl_automaton.envs import make_env
from torchrl_automaton.pipeline import compose, stages
from torchrl_automaton.trainers import (
    DQNConfig,
    counterfactual_transitions,
    find_automaton_transform,
    make_agent_env,
    offline_transitions,
)
from torchrl_automaton.trainers.baselines import reward_transforms_after


def fitted_q_iteration(env_name: str, episodes: int, seed: int) -> dict:
    cfg = compose([f"env={env_name}", f"dataset.episodes={episodes}", f"seed={seed}", "progress=false"])
    data = stages.collect(cfg)
    dfa = stages.learn_automaton(cfg, data)
    start = time.perf_counter()
    table = stages.plan_table(cfg, stages.surrogate(cfg, data), dfa).double()
    planned = time.perf_counter() - start
    base = make_env(env_name, **stages.env_kwargs(cfg))
    env = make_agent_env(base, DQNConfig(gamma=cfg.algo.gamma), dfa, **stages.product_reward(cfg))
    start = time.perf_counter()
    steps = offline_transitions(data, env)
    steps.set("position", data.steps["position"])
    steps.set(("next", "position"), data.steps["next", "position"])
    automaton = find_automaton_transform(env)
    rows = counterfactual_transitions(steps, automaton, reward_transforms_after(env, automaton))
    cell, omega, action = rows["position"], rows["automaton_state"], rows["action"]
    after, omega_after = rows["next", "position"], rows["next", "automaton_state"]
    reward = rows["next", "reward"].squeeze(-1).double()
    go_on = ~rows["next", "terminated"].squeeze(-1)
    S, Q, A = table.shape
    pair = (cell * Q + omega) * A + action
    count = torch.zeros(S * Q * A, dtype=torch.float64).index_add_(0, pair, torch.ones_like(reward))
    seen = count > 0
    q = torch.zeros(S, Q, A, dtype=torch.float64)
    for sweep in range(100_000):
        target = reward + cfg.algo.gamma * go_on * q[after, omega_after].max(-1).values
        summed = torch.zeros(S * Q * A, dtype=torch.float64).index_add_(0, pair, target)
        new = (summed / count.clamp_min(1)).view(S, Q, A)
        moved = float((new - q).abs().max())
        q = new
        if moved < 1e-12:
            break
    fitted = time.perf_counter() - start
    # A pair leads into a data-less product state when its successor (s', ω') has no seen action
    # and the step does not end the episode.
    left = seen.view(S, Q, A).any(-1)
    dead_end = torch.zeros(S * Q * A, dtype=torch.bool)
    dead_end[pair[go_on & ~left[after, omega_after]]] = True
    difference = (q.reshape(-1) - table.reshape(-1)).abs()
    clean = seen & ~dead_end
    return {"env": env_name, "episodes": data.num_episodes, "seen_pairs": int(seen.sum()),
            "max_dq_clean": float(difference[clean].max()), "into_data_less": int((seen & dead_end).sum()),
            "max_dq_all": float(difference[seen].max()), "sweeps": sweep + 1,
            "seconds_fqi": round(fitted, 2), "seconds_plan": round(planned, 2)}


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--envs", nargs="+", default=["dungeon_quest", "officeworld", "building_bridge",
                                                      "blind_craftsman"])
    parser.add_argument("--episodes", type=int, default=2000)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args(argv)
    torch.set_num_threads(1)
    print("| env | episodes | seen (cell, ω, a) pairs | max |ΔQ| (successor has data) | pairs into a data-less state "
          "| max |ΔQ| (all seen) | FQI sweeps | FQI s | plan s |")
    print("|---|---:|---:|---:|---:|---:|---:|---:|---:|")
    for env in args.envs:
        r = fitted_q_iteration(env, args.episodes, args.seed)
        print(f"| {r['env']} | {r['episodes']:,} | {r['seen_pairs']:,} | {r['max_dq_clean']:.1e} "
              f"| {r['into_data_less']} "
              f"| {r['max_dq_all']:.3f} | {r['sweeps']} | {r['seconds_fqi']} | {r['seconds_plan']} |", flush=True)


if __name__ == "__main__":
    main()
