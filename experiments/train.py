"""The whole pipeline (DESIGN.md, "The pipeline"), from the command line.

    python experiments/train.py                                  # OfficeWorld, DQN student, distillation
    python experiments/train.py env=dungeon_quest transfer=lifted       # or transfer=advice
    python experiments/train.py env=dungeon_quest algo=qlearning distill=false seed=3
    python experiments/train.py baseline=qas distill=false       # or crm / no_automaton
    python experiments/train.py dfa_source=ground_truth          # ablation: the env's true DFA
    python experiments/train.py --multirun env=officeworld,dungeon_quest distill=true,false seed=0,1,2

Stages, each writing its artifact into the Hydra run directory
(``outputs/train/<env>/<algo>-<baseline>-distill_<distill>/seed<seed>/`` by default):

1. collect labelled episodes in the student env → ``dataset/``, ``dataset_summary.json``;
2. traces → RPNI → ``dfa.json``, ``dfa.dot``, ``dfa.png`` (compared with the true task DFA);
3. the surrogate teacher MDP from transition counts → ``surrogate_model.pt``;
4. a tabular teacher in surrogate ⊗ DFA, planned by value iteration (``teacher_method=planning``,
   the default) or learned by Q-learning (``teacher_method=qlearning``, the paper's) →
   ``teacher.pt``, ``teacher_metrics.csv`` (and a learned teacher's ``teacher_curves.png``); its
   experience → ``automaton_q.pt`` and ``automaton_q.txt``;
5. the student in env ⊗ DFA, with the teacher's knowledge when ``distill=true`` by the
   ``transfer`` mode: ``lifted`` (the default: the teacher's table through φ_s as the start, the
   tabular student's table, a DQN network or a DDPG/TD3 critic fitted to it), ``advice``
   (potential-based advice Φ = V_T(φ_s(s), ω) added to the reward) or ``paper`` (the
   DistillationEstimator's ``Q_avg`` blend + init, §4.3) → ``student.pt``, ``student_metrics.csv``,
   ``curves.png``, the resumable ``student_checkpoint.pt``;
6. ``summary.json`` (final figures and the code's git commit; same code, config and seed ⇒ identical file) and
   ``timings.json`` (wall clock per stage), plus the torchrl logger's files under ``logs/``.

This script is Hydra glue: the stages are library calls, ``torchrl_automaton.pipeline.run``
(``stages``, ``planner``, ``artifacts``). Stages a method does not need are skipped (no surrogate
or teacher without distillation, no data or DFA for ``no_automaton``/``qas`` or with
``dfa_source=ground_truth`` and no distillation).
``dataset_path=``, ``dfa_path=`` and ``teacher_path=`` reuse an earlier run's artifacts;
``stop_after=surrogate`` ends after stage 3 (the automaton-learning half alone);
``resume=true`` continues an interrupted run in its run directory from the last student
checkpoint; ``skip_done=true`` returns at once where the run directory's ``summary.json``
already holds this configuration (a re-launched sweep runs only what is missing). The whole
config is validated before the first stage; a run holds its directory alone (``.lock``) and
records what it is in ``run.json``, which resume checks (docs/experiments.md, "What resume
guarantees"). Nothing loaded from disk runs code.
"""

from __future__ import annotations

from pathlib import Path

import hydra
import torch
from hydra.core.hydra_config import HydraConfig

from torchrl_automaton.pipeline import Summary, run, run_seeds
from torchrl_automaton.pipeline.config import Config


@hydra.main(version_base="1.3", config_path="../conf", config_name="train")
def main(cfg: Config) -> Summary | list[Summary]:
    torch.set_num_threads(1)  # batched envs on 2 cores: ~15× faster than the default threads
    hydra_cfg = HydraConfig.get()
    # seeds=[...]: every seed in this process, one run directory each (seed<N>/ under this one)
    runner = run if cfg.seeds is None else run_seeds
    return runner(cfg, Path(hydra_cfg.runtime.output_dir), env_group=hydra_cfg.runtime.choices.get("env"),
                  overrides=list(hydra_cfg.overrides.task))


if __name__ == "__main__":
    main()
