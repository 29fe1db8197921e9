"""What the tests of ``experiments/train.py`` share: the script, a tiny configuration, running it
as a user would (a subprocess), composing its config as Hydra does and running the pipeline
(in-process)."""

from __future__ import annotations

import csv
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SCRIPT = ROOT / "experiments" / "train.py"
# A small tabular one-shot run on Dungeon Quest: every stage, a few seconds each (loop=once: the
# tabular method's default loop on the grids is rounds, tests/test_rounds.py).
# env.eval_random_starts=0: the tabular seeds of a TINY sweep train as one seed batch
TINY = ("env=dungeon_quest", "algo=qlearning", "loop=once", "dataset.episodes=1500", "surrogate.episodes=300",
        "env.teacher_frames=2048", "env.frames.qlearning=2048", "env.eval_random_starts=0", "progress=false")


def run(*overrides, check=True, timeout=300):
    result = subprocess.run([sys.executable, str(SCRIPT), *overrides], cwd=ROOT, capture_output=True, text=True,
                            timeout=timeout)
    if check and result.returncode != 0:
        raise AssertionError(f"train.py {' '.join(overrides)} failed:\n"
                             f"{result.stdout[-3000:]}\n{result.stderr[-3000:]}")
    return result


def read_csv(path: Path) -> list[dict[str, float]]:
    with open(path, newline="") as f:
        return [{k: float(v) for k, v in row.items()} for row in csv.DictReader(f)]


def compose(*overrides, config_dir: Path | None = None):
    """The run's config as Hydra composes it for the command line (the schema is
    ``torchrl_automaton.pipeline.config``'s, registered on import).

    ``config_dir``: what ``train.py --config-dir DIR`` adds, another config dir on the search path
    (its ``env/NAME.yaml`` is then an ``env=NAME`` choice)."""
    from hydra import compose as hydra_compose
    from hydra import initialize_config_dir

    import torchrl_automaton.pipeline.config  # noqa: F401  (registers the schema)

    # hydra.searchpath is how a compose call gets what --config-dir gives the command line
    search = [] if config_dir is None else [f"hydra.searchpath=[file://{Path(config_dir).resolve()}]"]
    with initialize_config_dir(config_dir=str(ROOT / "conf"), version_base="1.3"):
        return hydra_compose("train", overrides=[*search, *overrides])


def error_text(err: BaseException) -> str:
    text = []
    while err is not None:
        text.append(str(err))
        err = err.__cause__
    return "\n".join(text)


def run_pipeline(out: Path, *overrides: str, config_dir: Path | None = None) -> dict:
    """The tiny run with ``overrides`` (and ``config_dir``, as :func:`compose`), in-process
    (``torchrl_automaton.pipeline.run``) into ``out``."""
    from torchrl_automaton.pipeline import run as pipeline_run

    return pipeline_run(compose(*TINY, *overrides, config_dir=config_dir), out)
