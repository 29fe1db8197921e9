"""A run directory that belongs to one run: one live process at a time, no stale temporary
files, and a record (``run.json``) of what the run is, so that a resumed run continues only the
run that was interrupted and reuses only artifacts it wrote itself.

``run.json`` holds the run's identity, the configuration of every stage and the provenance
(path and SHA-256) of every artifact it was given, the SHA-256 of every artifact it wrote and
the code version of each attempt. Resuming compares the identity field by field and each
artifact with its recorded digest.

The run never writes through a symbolic link: the lock is opened without following one, every
artifact is replaced by a rename (``write_atomic``), and a run directory that holds a link
anywhere inside it is refused before anything is written.
"""

from __future__ import annotations

import errno
import fcntl
import hashlib
import json
import os
import shutil
from collections.abc import Iterable
from pathlib import Path
from typing import Any

from torchrl_automaton._atomic import json_load_safe, write_atomic

__all__ = ["RunDirectory", "RunRecord", "differences", "digest", "provenance", "remove_artifacts", "symbolic_links"]

_FORMAT = "torchrl_automaton.run"
_VERSION = 1


def digest(path: str | os.PathLike) -> str:
    """SHA-256 of a file, or of a folder's files (their relative paths and contents, in order)."""
    path = Path(path)
    if not path.exists():
        raise ValueError(f"{os.fspath(path)!r} does not exist")
    files = [path] if path.is_file() else sorted(p for p in path.rglob("*") if p.is_file())
    total = hashlib.sha256()
    for file in files:
        if file != path:
            total.update(file.relative_to(path).as_posix().encode() + b"\0")
        with open(file, "rb") as handle:
            for block in iter(lambda: handle.read(1 << 20), b""):
                total.update(block)
    return total.hexdigest()


def provenance(path: str | os.PathLike) -> dict[str, str]:
    """``{"path": absolute path, "sha256": digest}`` of an artifact a run reuses."""
    return {"path": os.path.abspath(path), "sha256": digest(path)}


def differences(stored: Any, current: Any, prefix: str = "") -> list[str]:
    """Every dotted field where two JSON-like values differ, as ``"field: old → new"``."""
    if isinstance(stored, dict) and isinstance(current, dict):
        out = []
        for key in sorted(stored.keys() | current.keys(), key=str):
            name = f"{prefix}.{key}" if prefix else str(key)
            if key not in stored:
                out.append(f"{name}: (absent) → {current[key]!r}")
            elif key not in current:
                out.append(f"{name}: {stored[key]!r} → (absent)")
            else:
                out += differences(stored[key], current[key], name)
        return out
    return [] if stored == current else [f"{prefix}: {stored!r} → {current!r}"]


class RunRecord:
    """What a run directory holds: the run's ``identity``, the digests of its ``artifacts`` and
    the ``code`` version of each attempt (the first run, then each resumption under other code).

    ``replacing`` holds, for an artifact being replaced in place many times (the student
    checkpoint), the digest of the file on disk while its successor's digest is already in
    ``artifacts``: a kill between the two writes leaves a file that one of them names.

    Example:
        >>> import tempfile
        >>> from torchrl_automaton.pipeline import RunRecord
        >>> with tempfile.TemporaryDirectory() as tmp:
        ...     RunRecord({"config": {"seed": 0}}, {"dfa.json": "ab12"}).save(f"{tmp}/run.json")
        ...     again = RunRecord.load(f"{tmp}/run.json")
        >>> again.identity, again.artifacts
        ({'config': {'seed': 0}}, {'dfa.json': 'ab12'})
    """

    def __init__(self, identity: dict[str, Any], artifacts: dict[str, str] | None = None,
                 code: list[dict[str, Any]] | None = None, replacing: dict[str, str] | None = None) -> None:
        self.identity = identity
        self.artifacts = dict(artifacts or {})
        self.code = list(code or [])
        self.replacing = dict(replacing or {})

    def save(self, path: str | os.PathLike) -> None:
        """Write ``run.json`` atomically."""
        data = {"format": _FORMAT, "version": _VERSION, "identity": self.identity, "artifacts": self.artifacts,
                "code": self.code, "replacing": self.replacing}
        write_atomic(path, (json.dumps(data, indent=1, sort_keys=True) + "\n").encode(), "the run record")

    @classmethod
    def load(cls, path: str | os.PathLike) -> RunRecord:
        """Read ``run.json``; anything else raises ``ValueError`` naming ``path``."""
        data = json_load_safe(path, "run record")
        if not isinstance(data, dict) or data.get("format") != _FORMAT or data.get("version") != _VERSION:
            raise ValueError(f"{os.fspath(path)!r} is not a run record (format {_FORMAT!r} version {_VERSION})")
        identity, artifacts = data.get("identity"), data.get("artifacts")
        # a run.json written before code versions and replacements were recorded has neither
        code, replacing = data.get("code", []), data.get("replacing", {})
        if not isinstance(identity, dict) or not all(
                isinstance(table, dict) and all(isinstance(k, str) and isinstance(v, str) for k, v in table.items())
                for table in (artifacts, replacing)):
            raise ValueError(f"run record {os.fspath(path)!r} is corrupt: it needs an 'identity' object and an "
                             "'artifacts' object of digests")
        if not isinstance(code, list) or not all(isinstance(c, dict) for c in code):
            raise ValueError(f"run record {os.fspath(path)!r} is corrupt: 'code' must be a list of code versions")
        return cls(identity, artifacts, code, replacing)

    def verified(self, folder: Path, name: str) -> bool:
        """Whether ``folder / name`` exists as this run wrote it; ``False`` if it does not exist.

        Raises ``ValueError`` when it exists but this run did not write it, or it changed since.
        """
        path = folder / name
        if not path.exists():
            return False
        if name not in self.artifacts:
            raise ValueError(f"{path} was not written by this run (run.json has no record of it): remove it or "
                             "start the run afresh without resume=true")
        found = digest(path)
        if found == self.replacing.get(name):  # killed before its successor replaced it
            self.artifacts[name] = self.replacing.pop(name)
        if found != self.artifacts[name]:
            raise ValueError(f"{path} changed since this run wrote it (its SHA-256 differs from run.json's): "
                             "remove it or start the run afresh without resume=true")
        return True


def remove_artifacts(folder: Path, names: Iterable[str]) -> list[str]:
    """Remove the files and folders ``names`` of ``folder`` (each a run's own artifact); returns
    the names removed. Nothing else in ``folder`` is touched."""
    removed = []
    for name in names:
        path = folder / name
        if path.is_symlink() or not path.exists():
            continue  # a link is refused on entering the run directory, never followed
        if path.is_dir():
            shutil.rmtree(path)
        else:
            path.unlink()
        removed.append(name)
    return removed


def symbolic_links(folder: Path) -> list[Path]:
    """Every symbolic link inside ``folder``, at any depth (links are listed, never followed)."""
    links = []
    for parent, dirs, files in os.walk(folder):  # os.walk does not follow links into folders
        links += [Path(parent) / name for name in (*dirs, *files) if (Path(parent) / name).is_symlink()]
    return sorted(links)


class RunDirectory:
    """Hold a run directory for one process: ``with RunDirectory(path): ...``.

    Entering takes an exclusive ``flock`` on ``path/.lock`` (a second live process in the same
    directory gets ``RuntimeError``; the kernel drops the lock of a process that dies, so a
    crashed run never blocks the next), refuses a directory that holds a symbolic link anywhere
    inside it (``ValueError`` naming it: a run would write through it; the lock is opened
    without following one) and then removes the temporary files that an atomic write killed
    half-way left behind (``.*.tmp``, ``.*.old``): with the lock held, no other writer can own
    them.

    Example:
        >>> import tempfile
        >>> from torchrl_automaton.pipeline import RunDirectory
        >>> with tempfile.TemporaryDirectory() as tmp:
        ...     with RunDirectory(tmp):
        ...         try:
        ...             RunDirectory(tmp).__enter__()
        ...         except RuntimeError as err:
        ...             busy = "another process" in str(err)
        >>> busy
        True
    """

    def __init__(self, path: str | os.PathLike) -> None:
        self.path = Path(path)
        self._handle = None

    def __enter__(self) -> RunDirectory:
        self.path.mkdir(parents=True, exist_ok=True)
        lock = self.path / ".lock"
        try:
            fd = os.open(lock, os.O_RDWR | os.O_CREAT | os.O_NOFOLLOW | os.O_CLOEXEC, 0o666)
        except OSError as err:
            if err.errno == errno.ELOOP:
                raise ValueError(f"{lock} is a symbolic link: a run directory holds no links (the run would "
                                 "write through it); remove it") from err
            raise
        handle = os.fdopen(fd, "r+")
        try:
            fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError as err:
            handle.seek(0)
            owner = handle.read().strip()
            handle.close()
            if err.errno in (errno.EWOULDBLOCK, errno.EACCES):
                raise RuntimeError(f"another process ({owner or 'pid unknown'}) is running in {self.path}; two runs "
                                   "in one run directory would mix their artifacts") from err
            raise
        handle.seek(0)
        handle.truncate()
        handle.write(f"pid {os.getpid()} on {os.uname().nodename}\n")
        handle.flush()
        self._handle = handle
        links = symbolic_links(self.path)
        if links:
            self.__exit__()
            raise ValueError(f"{self.path} holds symbolic links ({', '.join(map(str, links))}): a run directory "
                             "holds no links (the run would write through them or mix another folder's files "
                             "into its own); remove them, or pass a reused artifact with dataset_path=, dfa_path= "
                             "or teacher_path=")
        for stale in [*self.path.glob(".*.tmp"), *self.path.glob(".*.old")]:
            if stale.is_dir():
                shutil.rmtree(stale, ignore_errors=True)
            else:
                stale.unlink(missing_ok=True)
        return self

    def __exit__(self, *exc: object) -> None:
        if self._handle is not None:
            fcntl.flock(self._handle, fcntl.LOCK_UN)
            self._handle.close()
            self._handle = None
