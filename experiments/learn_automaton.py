"""The student-to-teacher half of the pipeline (paper §4.2), from the command line.

    python experiments/learn_automaton.py                       # Dungeon Quest, seed 0
    python experiments/learn_automaton.py env=officeworld seed=3
    python experiments/learn_automaton.py --multirun env=officeworld,blind_craftsman seed=0,1

Stages, each writing its artifact into the Hydra run directory
(``outputs/learn_automaton/<env>/seed<seed>/``):

1. collect labelled episodes in the student env (uniform random + subgoal explorer)
   → ``dataset/`` (memory-mapped TensorDict) and ``dataset_summary.json``;
2. traces (symbol 0 dropped, every prefix labelled) → RPNI → ``dfa.json``, ``dfa.dot``,
   ``dfa.png``; compared with the env's ground-truth task automaton;
3. the surrogate teacher MDP from transition counts (student data abstracted by φ, or data from
   the small teacher map) → ``surrogate_model.pt``;
4. ``summary.json`` with every figure above and the wall-clock time of each stage.

Same config and seed ⇒ identical dataset, DFA and surrogate (and so ``summary.json`` up to the
timings, which are kept under ``seconds``).
"""

from __future__ import annotations

import json
import time
from dataclasses import dataclass, field
from pathlib import Path

import hydra
import torch
from hydra.core.config_store import ConfigStore
from hydra.core.hydra_config import HydraConfig
from omegaconf import MISSING, OmegaConf

from torchrl_automaton.automata import rpni
from torchrl_automaton.data import BehaviourConfig, OfflineDataset, collect_dataset
from torchrl_automaton.envs import make_env
from torchrl_automaton.surrogate import build_surrogate, source_role


@dataclass
class EnvConfig:
    name: str = MISSING
    surrogate_source: str = "teacher_env"
    factor: int = 2
    grid_shape: list[int] = field(default_factory=lambda: [5, 5])
    time_limit: int | None = None


@dataclass
class DatasetConfig:
    episodes: int = 2000
    batch_size: int = 1024
    explorer_fraction: float = 0.75
    epsilon: float = 0.3
    path: str | None = None


@dataclass
class RpniConfig:
    collapse_repeats: bool = False


@dataclass
class SurrogateConfig:
    source: str = "teacher_env"
    episodes: int = 2000
    alpha: float = 0.0
    support: str = "observed"


@dataclass
class Config:
    env: EnvConfig = field(default_factory=EnvConfig)
    seed: int = 0
    dataset: DatasetConfig = field(default_factory=DatasetConfig)
    rpni: RpniConfig = field(default_factory=RpniConfig)
    surrogate: SurrogateConfig = field(default_factory=SurrogateConfig)


ConfigStore.instance().store(name="learn_automaton_schema", node=Config)


def write_json(path: Path, data: dict) -> None:
    from torchrl_automaton._atomic import write_atomic

    write_atomic(path, (json.dumps(data, indent=1, sort_keys=True) + "\n").encode())


@hydra.main(version_base="1.3", config_path="../conf", config_name="learn_automaton")
def main(cfg: Config) -> dict:
    torch.set_num_threads(1)  # batched envs on 2 cores: ~15× faster than the default threads
    out = Path(HydraConfig.get().runtime.output_dir)
    env_kwargs = {} if cfg.env.time_limit is None else {"time_limit": cfg.env.time_limit}
    student = make_env(cfg.env.name, role="student", batch_size=[1], **env_kwargs)
    seconds = {}
    behaviour = BehaviourConfig(cfg.dataset.explorer_fraction, cfg.dataset.epsilon)

    # 1. offline data from the student env
    start = time.perf_counter()
    if cfg.dataset.path is not None:
        dataset = OfflineDataset.load(cfg.dataset.path, env=student)
    else:
        dataset = collect_dataset(cfg.env.name, "student", cfg.dataset.episodes, batch_size=cfg.dataset.batch_size,
                                  behaviour=behaviour, seed=cfg.seed, path=out / "dataset", **env_kwargs)
    summary = dataset.summary()
    write_json(out / "dataset_summary.json", summary.to_dict())
    seconds["collect"] = time.perf_counter() - start
    print(f"[1/3] dataset: {summary}".replace("\n", "\n      "))

    # 2. the task automaton
    start = time.perf_counter()
    dfa = rpni(dataset.traces(collapse_repeats=cfg.rpni.collapse_repeats),
               alphabet_size=len(dataset.alphabet), alphabet=dataset.alphabet)
    dfa.save(out / "dfa.json")
    (out / "dfa.dot").write_text(dfa.to_dot())
    dfa.draw(out / "dfa.png")
    truth = student.task_dfa()
    counterexample = dfa.equivalent(truth)
    seconds["rpni"] = time.perf_counter() - start
    verdict = "equivalent to the ground truth" if counterexample is None else \
        f"differs from the ground truth on {[dfa.alphabet[a] for a in counterexample]}"
    print(f"[2/3] RPNI: {dfa.num_states} states ({truth.num_states} in the true task DFA), {verdict}")

    # 3. the surrogate teacher MDP
    start = time.perf_counter()
    source = cfg.surrogate.source
    surrogate_data = dataset if source_role(source) == "student" else collect_dataset(
        cfg.env.name, "teacher", cfg.surrogate.episodes, batch_size=cfg.dataset.batch_size, behaviour=behaviour,
        seed=cfg.seed)
    surrogate = build_surrogate(cfg.env.name, source, dataset=surrogate_data, seed=cfg.seed,
                                alpha=cfg.surrogate.alpha, support=cfg.surrogate.support,
                                factor=cfg.env.factor, grid_shape=cfg.env.grid_shape, time_limit=cfg.env.time_limit)
    surrogate.model.save(out / "surrogate_model.pt")
    seconds["surrogate"] = time.perf_counter() - start
    model = surrogate.model
    print(f"[3/3] surrogate ({source}): {model.num_states} abstract states × {model.num_actions} actions, "
          f"{int(model.counts.sum()):,} transitions counted")

    result = {
        "config": OmegaConf.to_container(cfg, resolve=True),
        "dataset": summary.to_dict(),
        "dfa": {"states": dfa.num_states, "true_states": truth.num_states,
                "equivalent_to_truth": counterexample is None, "counterexample": counterexample},
        "surrogate": {"source": source, "states": model.num_states, "actions": model.num_actions,
                      "transitions": int(model.counts.sum())},
        "seconds": {k: round(v, 3) for k, v in seconds.items()},
    }
    write_json(out / "summary.json", result)
    print(f"Wrote {out}: dataset/, dataset_summary.json, dfa.json, dfa.dot, dfa.png, surrogate_model.pt, "
          f"summary.json ({sum(seconds.values()):.1f} s in all).")
    return result


if __name__ == "__main__":
    main()
