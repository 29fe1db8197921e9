"""A run that its cluster restarted continues where it stopped.

SLURM restarts a batch job from its first line when the job is requeued: by ``scontrol
requeue`` (an administrator, a preemption) or by submitit itself when the job reaches its time
limit (Hydra's ``hydra.launcher.max_num_timeout``). The restarted job runs the same command in
the same run directory, with ``SLURM_RESTART_COUNT`` > 0 in its environment. Such a run resumes
as ``resume=true`` would, with all of resume's checks (``run.json``'s identity, the artifacts'
digests, the checkpoint's configuration): it reuses the dataset, DFA and teacher it wrote and
continues the student from ``student_checkpoint.pt``.

At its time limit submitit requeues the job from a signal handler and then calls ``sys.exit``,
wherever the run is. The ``SystemExit`` must reach submitit as itself: submitit then writes no
result, and the restarted job's result is the one the sweep waits for. ``exits_kept`` sees to it
where a library turns the exit into another error (see there).

A test that must stop a job while its student trains sets ``TORCHRL_AUTOMATON_HOLD`` to a file
that exists: the run then waits after each student checkpoint while the file exists
(:func:`hold_after_checkpoint`), so the job is interrupted mid-student by construction rather
than by timing.
"""

from __future__ import annotations

import contextlib
import os
import time
from collections.abc import Iterator, Mapping
from pathlib import Path

__all__ = ["HOLD", "exits_kept", "hold_after_checkpoint", "restart_count", "resume_on_restart"]

HOLD = "TORCHRL_AUTOMATON_HOLD"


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
        >>> with tempfile.TemporaryDirectory() as tmp:  # doctest: +ELLIPSIS
        ...     first = resume_on_restart(False, tmp, {"SLURM_RESTART_COUNT": "1"})
        ...     _ = (Path(tmp) / "run.json").write_text("{}")
        ...     restarted = resume_on_restart(False, tmp, {"SLURM_RESTART_COUNT": "1", "SLURM_JOB_ID": "7"})
        ...     fresh = resume_on_restart(False, tmp, {"SLURM_RESTART_COUNT": "0"})
        SLURM restarted job 7 (1 restart): resuming ... as resume=true would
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


def hold_after_checkpoint(checkpoint: str | os.PathLike, environ: Mapping[str, str] | None = None) -> None:
    """Wait while the file ``$TORCHRL_AUTOMATON_HOLD`` names exists (a test's hold on a run just
    after it wrote its ``checkpoint``); return at once without the variable or the file.

    Example:
        >>> import tempfile
        >>> from pathlib import Path
        >>> from torchrl_automaton.pipeline import hold_after_checkpoint
        >>> with tempfile.TemporaryDirectory() as tmp:
        ...     hold_after_checkpoint(f"{tmp}/student_checkpoint.pt", {"TORCHRL_AUTOMATON_HOLD": f"{tmp}/absent"})
    """
    environ = os.environ if environ is None else environ
    hold = environ.get(HOLD)
    if not hold or not os.path.exists(hold):
        return
    print(f"holding after {os.fspath(checkpoint)} while {hold} exists ({HOLD})", flush=True)
    while os.path.exists(hold):
        time.sleep(0.1)


@contextlib.contextmanager
def exits_kept() -> Iterator[None]:
    """Re-raise a ``SystemExit`` or ``KeyboardInterrupt`` that code inside the block turned into
    another exception while handling it.

    tensordict's ``to_module`` context (in torchrl's DQN loss, among others) returns a
    TensorDict from ``__exit__``; when an exception passes through it, Python tests that value
    for truth, which raises ``RuntimeError: Converting a tensordict to boolean value is not
    permitted`` with the original exception as its context. For submitit's ``sys.exit`` after a
    timeout requeue, Hydra would record that ``RuntimeError`` as the run's failure and the sweep
    would fail, although SLURM runs the job again.

    Example:
        >>> from torchrl_automaton.pipeline import exits_kept
        >>> class Truthless:
        ...     def __bool__(self):
        ...         raise RuntimeError("no truth value")
        >>> class Context:
        ...     def __enter__(self):
        ...         return self
        ...     def __exit__(self, *exc):
        ...         return Truthless()  # Python tests it for truth when an exception passes
        >>> try:
        ...     with exits_kept(), Context():
        ...         raise SystemExit(-1)
        ... except BaseException as err:
        ...     caught = err
        >>> type(caught).__name__, caught.code
        ('SystemExit', -1)
    """
    try:
        yield
    except Exception as err:
        cause = err.__context__
        while cause is not None:
            if isinstance(cause, (SystemExit, KeyboardInterrupt)):
                raise cause from err
            cause = cause.__context__
        raise
