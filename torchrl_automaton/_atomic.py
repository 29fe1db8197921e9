"""Artifact files: atomic writes (a crash or a kill never leaves a half-written artifact behind),
clear errors when the disk is full, and reads that never run code."""

from __future__ import annotations

import errno
import io
import json
import os
import pickle
import shutil
import tempfile
from pathlib import Path
from typing import Any

#: the largest JSON file the pipeline reads (its run.json, summary.json, a dataset's meta.json and
#: a DFA file are kilobytes): checked before the file is read, so a huge one fails at once
MAX_JSON_BYTES = 8 * 2**20
#: the deepest nesting of objects and arrays in a JSON document the pipeline reads (its files nest
#: a few levels; json itself fails with a bare RecursionError near Python's recursion limit)
MAX_JSON_DEPTH = 32


def _umask() -> int:
    # os.umask can only be read by setting it; put it straight back.
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


def file_mode() -> int:
    """The mode ``open()`` would give a new file under the current umask (mkstemp's is 0600)."""
    return 0o666 & ~_umask()


def dir_mode() -> int:
    """The mode ``mkdir()`` would give a new folder under the current umask (mkdtemp's is 0700)."""
    return 0o777 & ~_umask()


def io_error(err: OSError, path: str | os.PathLike, what: str) -> OSError:
    """``err`` again with a message that names what was being written and where."""
    reason = "the disk is full" if err.errno in (errno.ENOSPC, errno.EDQUOT) else (err.strerror or str(err))
    out = OSError(err.errno, f"could not write {what} to {os.fspath(path)}: {reason}")
    out.filename = os.fspath(path)
    return out


def ensure_free_space(folder: str | os.PathLike, nbytes: int, what: str) -> None:
    """Raise ``OSError(ENOSPC)`` naming ``what`` unless ``folder``'s filesystem has ``nbytes`` free.

    Memory-mapped writes cannot report a full disk: the kernel kills the writer with SIGBUS. So
    the space for a memory-mapped artifact is checked before it is written.
    """
    free = shutil.disk_usage(folder).free
    if free < nbytes:
        raise OSError(errno.ENOSPC, f"could not write {what} to {os.fspath(folder)}: it needs {nbytes:,} bytes and "
                                    f"the disk has {free:,} free")


def write_atomic(path: str | os.PathLike, data: bytes, what: str | None = None) -> None:
    """Write ``data`` to ``path`` through a temporary file in the same folder and a rename.

    The file gets the mode the umask allows, as ``open()`` would. An ``OSError`` (a full disk,
    say) names ``path`` and ``what``, and the temporary file is removed on every failure.
    """
    path = Path(path)
    what = what or path.name
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    except OSError as err:
        raise io_error(err, path, what) from err
    try:
        with os.fdopen(fd, "wb") as handle:
            handle.write(data)
            handle.flush()
            os.fsync(handle.fileno())
        os.chmod(tmp, file_mode())
        os.replace(tmp, path)
    except BaseException as err:
        os.unlink(tmp)
        if isinstance(err, OSError):
            raise io_error(err, path, what) from err
        raise


def torch_bytes(obj: Any) -> bytes:
    """What ``torch.save(obj)`` writes, in memory."""
    import torch

    buffer = io.BytesIO()
    torch.save(obj, buffer)
    return buffer.getvalue()


def torch_save_atomic(obj: Any, path: str | os.PathLike, what: str | None = None) -> None:
    """``torch.save(obj)`` to ``path`` atomically (serialized in memory, then :func:`write_atomic`)."""
    write_atomic(path, torch_bytes(obj), what)


def torch_load_safe(path: str | os.PathLike, what: str) -> Any:
    """``torch.load(path, weights_only=True)``: tensors and plain containers only, no code runs.

    Raises ``ValueError`` naming ``what`` and ``path`` when the file is missing, a folder, truncated,
    foreign, or holds anything but tensors, numbers, strings, lists, tuples and dicts (a pickled
    object is refused before it is built).
    """
    import torch

    path = Path(path)
    if not path.is_file():
        raise ValueError(f"{what} {os.fspath(path)!r} is not a file" if path.exists()
                         else f"{what} {os.fspath(path)!r} does not exist")
    try:
        return torch.load(path, map_location="cpu", weights_only=True)
    except pickle.UnpicklingError as err:
        if "weights only" in str(err).lower():
            # torch's own message suggests loading without weights_only, which would run the payload.
            raise ValueError(f"{os.fspath(path)!r} is not a readable {what}: it is not a torch file of tensors and "
                             "plain containers only (anything else is refused: loading it could run code)") from err
        raise ValueError(f"{os.fspath(path)!r} is not a readable {what}: {err}") from err
    except Exception as err:  # torch raises many types on a truncated or foreign file
        raise ValueError(f"{os.fspath(path)!r} is not a readable {what}: {type(err).__name__}: {err}") from err


def json_loads_safe(text: str, what: str) -> Any:
    """``json.loads(text)``, refusing with ``ValueError`` naming ``what`` a document that is not
    JSON or nests deeper than :data:`MAX_JSON_DEPTH` (json's own RecursionError included)."""
    try:
        data = json.loads(text)
    except (json.JSONDecodeError, RecursionError) as err:
        reason = "it nests too deeply" if isinstance(err, RecursionError) else str(err)
        raise ValueError(f"{what} is not valid JSON: {reason}") from err
    # Iterative, not recursive: a deep document must not overflow this check either.
    stack = [(data, 1)]
    while stack:
        node, depth = stack.pop()
        if isinstance(node, (dict, list)):
            if depth > MAX_JSON_DEPTH:
                raise ValueError(f"{what} nests objects and arrays deeper than {MAX_JSON_DEPTH} levels")
            stack.extend((child, depth + 1) for child in (node.values() if isinstance(node, dict) else node))
    return data


def json_load_safe(path: str | os.PathLike, what: str, max_bytes: int = MAX_JSON_BYTES) -> Any:
    """The JSON document in ``path``; ``ValueError`` naming ``what`` and ``path`` when the file is
    missing, not a file, larger than ``max_bytes`` (checked before it is read), not UTF-8 text or
    not JSON (:func:`json_loads_safe`)."""
    path = Path(path)
    where = f"{what} {os.fspath(path)!r}"
    if not path.is_file():
        raise ValueError(f"{where} {'is not a file' if path.exists() else 'does not exist'}")
    size = path.stat().st_size
    if size > max_bytes:
        raise ValueError(f"{where} has {size:,} bytes, more than the {max_bytes:,} a {what} may have")
    try:
        text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as err:
        raise ValueError(f"{where} is not readable JSON text: {err}") from err
    return json_loads_safe(text, where)


def savefig_atomic(fig: Any, path: str | os.PathLike, dpi: int) -> None:
    """A matplotlib figure as a PNG at ``path``, atomically (the caller closes the figure)."""
    buffer = io.BytesIO()
    fig.savefig(buffer, format="png", dpi=dpi, bbox_inches="tight")
    write_atomic(path, buffer.getvalue())
