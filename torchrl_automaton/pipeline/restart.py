"""A run that its cluster restarted continues where it stopped.

SLURM restarts a batch job from its first line when the job is requeued: by ``scontrol
requeue`` (an administrator, a preemption) or by submitit itself when the job reaches its time
limit (Hydra's ``hydra.launcher.max_num_timeout``). The restarted job runs the same command in
the same run directory, with ``SLURM_RESTART_COUNT`` > 0 in its environment. Such a run resumes
as ``resume=true`` would, with all of resume's checks (``run.json``'s identity, the artifacts'
digests, the checkpoint's configuration): it reuses the dataset, DFA and teacher it wrote and
continues the student from ``student_checkpoint.pt``.
"""

from __future__ import annotations

import os
from collections.abc import Mapping
from pathlib import Path

__all__ = ["restart_count", "resume_on_restart"]


def restart_count(environ: Mapping[str, str] | None = None) -> int:
    """How many times SLURM restarted this job (``SLURM_RESTART_COUNT``); 0 outside SLURM.

    Example:
        >>> from torchrl_automaton.pipeline import restart_count
        >>> restart_count({}), restart_count({"SLURM_RESTART_COUNT": "2"})
        (0, 2)
    """
    environ = os.environ if environ is None else environ
    value = environ.get("SLURM_RESTART_COUNT", "").strip()
    if not value:
        return 0
    try:
        count = int(value)
    except ValueError:
        raise ValueError(f"SLURM_RESTART_COUNT must be a count of restarts, got {value!r}") from None
    if count < 0:
        raise ValueError(f"SLURM_RESTART_COUNT must be >= 0, got {count}")
    return count


def resume_on_restart(resume: bool, out: str | os.PathLike, environ: Mapping[str, str] | None = None) -> bool:
    """Whether the run in ``out`` resumes: when asked (``resume``), or when this is a restarted
    SLURM job and the run directory holds a run record (``run.json``: the first attempt got as
    far as its first stage). A restart before that starts afresh, as the first attempt did.

    Example:
        >>> import tempfile
        >>> from pathlib import Path
        >>> from torchrl_automaton.pipeline import resume_on_restart
        >>> with tempfile.TemporaryDirectory() as tmp:
        ...     first = resume_on_restart(False, tmp, {"SLURM_RESTART_COUNT": "1"})
        ...     _ = (Path(tmp) / "run.json").write_text("{}")
        ...     restarted = resume_on_restart(False, tmp, {"SLURM_RESTART_COUNT": "1"})
        ...     fresh = resume_on_restart(False, tmp, {"SLURM_RESTART_COUNT": "0"})
        >>> first, restarted, fresh
        (False, True, False)
    """
    if resume:
        return True
    count = restart_count(environ)
    if count == 0 or not (Path(out) / "run.json").exists():
        return False
    environ = os.environ if environ is None else environ
    print(f"SLURM restarted job {environ.get('SLURM_JOB_ID', '?')} ({count} restart{'s' * (count > 1)}): "
          f"resuming {os.fspath(out)} as resume=true would")
    return True
