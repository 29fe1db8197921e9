"""The method as library calls (DESIGN.md, "The pipeline").

* :func:`compose` — the config as ``train.py`` composes it, from Python (``config_dir``: a
  ``--config-dir`` of the user's groups);
* :func:`run` — ``run(cfg, out) -> Summary``: the whole method in one run directory;
  :func:`run_seeds` — ``cfg.seeds`` in one process, one run directory each, the tabular
  students as one seed batch;
* :mod:`~torchrl_automaton.pipeline.stages` — one function per stage (``collect``,
  ``learn_automaton``, ``surrogate``, ``teacher``, ``student``), each returning a typed artifact
  (:mod:`~torchrl_automaton.pipeline.artifacts`) with ``save``/``load`` in a safe format;
* :func:`plan` — which stages a method needs and which artifacts a run reads instead;
  :mod:`~torchrl_automaton.pipeline.inputs` — those artifacts read and checked against the run
  before its first stage;
* :mod:`~torchrl_automaton.pipeline.config` — the config schema (Hydra's ``train_schema``) and
  its validation; :func:`build_surrogate` — a registered env's surrogate from one ``source``;
* the run directory a run owns (one process at a time, a record of its identity and artifacts,
  resume that reuses only what the run wrote, and that a restarted SLURM job does by itself).

Example:
    >>> from hydra import compose, initialize_config_dir
    >>> from pathlib import Path
    >>> import tempfile, torchrl_automaton
    >>> from torchrl_automaton.pipeline import run
    >>> conf = Path(torchrl_automaton.__file__).resolve().parents[1] / "conf"
    >>> with initialize_config_dir(config_dir=str(conf), version_base="1.3"):
    ...     cfg = compose("train", overrides=["env=dungeon_quest", "algo=qlearning", "distill=false",
    ...                                       "baseline=no_automaton", "env.frames.qlearning=1024",
    ...                                       "progress=false", "logger=none"])
    >>> with tempfile.TemporaryDirectory() as out:
    ...     summary = run(cfg, out)  # doctest: +ELLIPSIS
    [student] ...
    >>> sorted(summary)
    ['code', 'config', 'frames', 'student']
"""

from torchrl_automaton.pipeline.artifacts import Student, Summary, Surrogate, curve_figures
from torchrl_automaton.pipeline.composition import compose
from torchrl_automaton.pipeline.planner import Plan, plan
from torchrl_automaton.pipeline.restart import HOLD, exits_kept, hold_after_checkpoint, restart_count, resume_on_restart
from torchrl_automaton.pipeline.run import code_version, make_logger, run, run_seeds, seed_dir
from torchrl_automaton.pipeline.run_dir import RunDirectory, RunRecord, differences, digest, provenance
from torchrl_automaton.pipeline.surrogate_data import SOURCES, build_surrogate, default_abstractions, source_role

__all__ = ["HOLD", "SOURCES", "Plan", "RunDirectory", "RunRecord", "Student", "Summary", "Surrogate",
           "build_surrogate", "code_version", "compose", "curve_figures", "default_abstractions", "differences",
           "digest", "exits_kept", "hold_after_checkpoint", "make_logger", "plan", "provenance", "restart_count",
           "resume_on_restart", "run", "run_seeds", "seed_dir", "source_role"]
