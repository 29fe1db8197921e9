"""The method as library calls. So far: the run directory a pipeline run owns (one process at a
time, a record of its identity and artifacts, resume that reuses only what the run wrote, and that a
restarted SLURM job does by itself), and, in :mod:`torchrl_automaton.pipeline.config`, the run's
configuration schema with its validation (imported on its own: it registers Hydra's schema)."""

from torchrl_automaton.pipeline.restart import exits_kept, restart_count, resume_on_restart
from torchrl_automaton.pipeline.run_dir import RunDirectory, RunRecord, differences, digest, provenance

__all__ = ["RunDirectory", "RunRecord", "differences", "digest", "provenance", "exits_kept", "restart_count",
           "resume_on_restart"]
