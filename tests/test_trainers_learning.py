"""Learning checks of the shared loop (``pytest -m slow``): seeded, asserting success rates only.

Runtimes on the 2-core shared CPU (1 torch thread) are in ``docs/training.md``.
"""

from __future__ import annotations

import pytest
import torch

from torchrl_automaton.envs import make_env
from torchrl_automaton.trainers import QLearningConfig, TrainConfig, make_agent_env, train

pytestmark = pytest.mark.slow

torch.set_num_threads(1)

# γ = 0.99 with a step cost of 0.01 ≥ (1 − γ)·max|Φ|: standing still in a non-accepting state
# then earns ≤ 0 (with γ·Φ(ω) − Φ(ω) = (1 − γ)|Φ| > 0 alone, loitering pays; see docs/training.md).
GAMMA, STEP_COST = 0.99, 0.01
DQ_DFA = make_env("dungeon_quest").task_dfa()


def tabular(**kwargs) -> QLearningConfig:
    base = {"algo": "qlearning", "target_update": "none", "replay": False, "batch_size": 1, "lr": 0.5, "gamma": GAMMA,
                "frames_per_batch": 64, "num_envs": 16, "eval_episodes": 16, "eps_end": 0.1}
    return QLearningConfig(**{**base, **kwargs})


def surrogate_teacher(frames: int = 20_000):
    """Tabular teacher in the learned 5×5 surrogate (teacher-map data) ⊗ the ground-truth DFA."""
    from torchrl_automaton.pipeline import build_surrogate
    from torchrl_automaton.surrogate import SurrogateEnv

    cfg = tabular(total_frames=frames, eval_every=frames // 4, eps_frames=frames // 2, buffer_size=frames)
    model = build_surrogate("dungeon_quest", "teacher_env", seed=0).model

    def env_fn(batch_size: int, seed: int):
        env = SurrogateEnv(model, time_limit=50, batch_size=[batch_size], seed=seed)
        return make_agent_env(env, cfg, DQ_DFA, step_cost=STEP_COST)

    # The surrogate's own reward is 0; its success is acceptance by the DFA.
    return train(env_fn, cfg, eval_reward_key="reward")


def test_tabular_teacher_in_surrogate_succeeds():
    result = surrogate_teacher()
    assert result.final["success_rate"] >= 0.9


def test_tabular_teacher_in_teacher_map_succeeds():
    cfg = tabular(total_frames=20_000, eval_every=5_000, eps_frames=10_000)

    def env_fn(batch_size: int, seed: int):
        base = make_env("dungeon_quest", role="teacher", batch_size=[batch_size], seed=seed)
        return make_agent_env(base, cfg, DQ_DFA, step_cost=STEP_COST)

    result = train(env_fn, cfg)
    assert result.final["success_rate"] >= 0.9


def student_env_fn(cfg: TrainConfig):
    def env_fn(batch_size: int, seed: int):
        base = make_env("dungeon_quest", batch_size=[batch_size], seed=seed)
        return make_agent_env(base, cfg, DQ_DFA, step_cost=STEP_COST)

    return env_fn


STUDENT_FRAMES = 60_000


def test_tabular_student_dungeon_quest_no_distill():
    cfg = tabular(total_frames=STUDENT_FRAMES, eval_every=STUDENT_FRAMES // 10, eps_frames=STUDENT_FRAMES // 2)
    assert train(student_env_fn(cfg), cfg).final["success_rate"] >= 0.9


def test_distilled_tabular_student_dungeon_quest():
    # Paper §4.3: the student's table starts from the teacher's automaton-level values and its
    # targets blend in Q_avg. Without the initialisation (distillation targets alone) the student
    # stayed at 0% for 60k frames: visited entries were pulled up to Q_avg while unvisited ones
    # stayed at 0, which ends exploration (docs/training.md).
    from torchrl_automaton.objectives import AutomatonQ, DistillationDQNLoss, init_table_from_automaton_q
    from torchrl_automaton.trainers import build_agent

    teacher = surrogate_teacher()
    automaton_q = AutomatonQ.from_experience(teacher.replay_buffer[:], teacher.agent.policy[0],
                                             DQ_DFA.num_states, DQ_DFA.alphabet_size)
    cfg = tabular(baseline="distill", total_frames=STUDENT_FRAMES, eval_every=STUDENT_FRAMES // 10,
                  eps_frames=STUDENT_FRAMES // 2)
    env_fn = student_env_fn(cfg)
    torch.manual_seed(cfg.seed)
    env = env_fn(cfg.num_envs, cfg.seed)
    agent = build_agent(env, cfg, loss_cls=DistillationDQNLoss, loss_kwargs={"automaton_q": automaton_q, "rho": 0.99})
    init_table_from_automaton_q(agent.policy[0].module, automaton_q)
    result = train(env, cfg, eval_env=env_fn(cfg.eval_episodes, cfg.seed + 1), agent=agent)
    assert result.final["success_rate"] >= 0.9


def test_main_command_dqn_officeworld(tmp_path):
    # The main command (README) as the user runs it: learned DFA, surrogate from the teacher map,
    # tabular teacher, DQN student distilled from it, conf/algo/dqn.yaml's 600k frames. Seed 0
    # reached 90% at 450k in the sweep (docs/RESULTS.md). A hand-assembled double-DQN check at
    # 200k frames, which had passed only at its last evaluation, stayed at 0% on 2026-12-16
    # with the code of 2026-12-14 too (docs/training.md): too close to its budget to check anything.
    import json
    import subprocess
    import sys
    from pathlib import Path

    script = Path(__file__).resolve().parents[1] / "experiments" / "train.py"
    out = tmp_path / "main"
    subprocess.run([sys.executable, str(script), "env=officeworld", "algo=dqn", "distill=true", "seed=0",
                    "progress=false", "logger=none", f"hydra.run.dir={out}"], check=True, capture_output=True)
    summary = json.loads((out / "summary.json").read_text())
    assert summary["config"]["distill"] and summary["config"]["algo"]["algo"] == "dqn"
    assert summary["student"]["success_rate"] >= 0.9


def test_td3_distilled_continuous_dungeon_quest(tmp_path):
    # The committed recipe through the user's entry point (docs/training.md "TD3: the teacher's
    # quality, then an actor prior"): learned DFA and surrogate, the planned tabular teacher (the
    # default since 2026-12-20; seed 0 then reached 90% at 120k frames), the critic fitted to its
    # lifted table and the actor greedy on it, conf/algo/td3.yaml.
    import json
    import subprocess
    import sys
    from pathlib import Path

    script = Path(__file__).resolve().parents[1] / "experiments" / "train.py"
    out = tmp_path / "td3"
    subprocess.run([sys.executable, str(script), "env=dungeon_quest_continuous", "algo=td3", "seed=0",
                    "progress=false", "logger=none", f"hydra.run.dir={out}"], check=True, capture_output=True)
    summary = json.loads((out / "summary.json").read_text())
    assert summary["config"]["distill"] and summary["config"]["distill_init"]
    assert summary["student"]["success_rate"] > 0.0
