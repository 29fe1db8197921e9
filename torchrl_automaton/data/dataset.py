"""The offline dataset: labelled episodes stored as a memory-mapped TensorDict.

Layout (flat, no padding)
    ``steps`` is a TensorDict ``[num_steps]`` holding every transition of every episode, episode
    after episode and in time order inside an episode:

    * ``position``: the position before the step (long ``[M]`` for grids, float ``[M, 2]`` on
      the plane), ``("next", "position")`` the position after it;
    * ``action``: a long index ``[M]`` for discrete actions (one-hot actions are stored as their
      index), or the float vector ``[M, d]`` for continuous ones;
    * ``label``: long ``[M]``, the event of the step (DESIGN "Labels are events");
    * optionally ``observation`` and ``("next", "observation")``.

    ``episodes`` is a TensorDict ``[num_episodes]``: ``start`` (offset of the first step in
    ``steps``), ``length`` (≥ 1), ``end`` (an :class:`~torchrl_automaton.automata.EpisodeEnd`)
    and ``explorer`` (bool: driven by the subgoal explorer rather than uniform random).

On disk
    A folder with ``data/`` (``TensorDict.memmap_`` of ``{"steps": …, "episodes": …}``),
    ``meta.json`` (format, version, env, alphabet, position/action signature, seed, behaviour)
    and ``summary.json``. ``meta.json`` also records the size and SHA-256 of every file under
    ``data/``: tensordict maps a truncated file without complaint (it pads it with zeros), so
    the loader checks them itself. The folder is written next to its destination and renamed
    into place, so a crash never leaves a dataset that loads half-written.
    :meth:`OfflineDataset.load` maps the tensors without reading them into memory and needs no
    env; given an env, it checks that the dataset fits it.
"""

from __future__ import annotations

import hashlib
import json
import os
import shutil
import tempfile
from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path, PurePosixPath
from typing import Any

import torch
from tensordict import TensorDict, TensorDictBase
from torchrl.envs import EnvBase

from torchrl_automaton._atomic import dir_mode, ensure_free_space, io_error, json_load_safe, write_atomic
from torchrl_automaton.automata import EpisodeEnd, episode_traces

__all__ = ["FORMAT", "FORMAT_VERSION", "DatasetSummary", "OfflineDataset", "env_signature"]

FORMAT = "torchrl_automaton.offline_dataset"
FORMAT_VERSION = 1

_DTYPES = {"int64": torch.int64, "float32": torch.float32, "float64": torch.float64, "int32": torch.int32}


def _dtype_name(dtype: torch.dtype) -> str:
    return str(dtype).removeprefix("torch.")


def env_signature(env: EnvBase) -> dict[str, Any]:
    """What a dataset must agree on with an env: alphabet, position and action format, grid.

    Returns a JSON-able dict with ``alphabet``, ``position`` (``shape`` per row, ``dtype``,
    ``n`` = number of cells or ``None``), ``action`` (``kind`` ``"discrete"`` with ``n``, or
    ``"box"`` with ``shape``), ``grid_shape`` (or ``None``) and ``time_limit`` (or ``None``).

    Example:
        >>> from torchrl_automaton.data import env_signature
        >>> from torchrl_automaton.envs import make_env
        >>> sig = env_signature(make_env("dungeon_quest", batch_size=[3]))
        >>> sig["position"], sig["action"], sig["grid_shape"]
        ({'shape': [], 'dtype': 'int64', 'n': 100}, {'kind': 'discrete', 'n': 4}, [10, 10])
    """
    from torchrl.data import Categorical, OneHot

    alphabet = getattr(env, "alphabet", None)
    if alphabet is None:
        raise TypeError(f"the env must expose its label alphabet as env.alphabet, {type(env).__name__} does not")
    batch_dims = len(env.batch_size)
    obs_spec = env.observation_spec
    for key in ("position", "label"):
        if key not in obs_spec:
            raise ValueError(f"the env's observation spec has no {key!r} entry; offline datasets need it")
    pos_spec = obs_spec["position"]
    n_cells = int(pos_spec.space.n) if isinstance(pos_spec, Categorical) and not isinstance(pos_spec, OneHot) else None
    act_spec = env.action_spec
    if isinstance(act_spec, (Categorical, OneHot)):
        action = {"kind": "discrete", "n": int(act_spec.space.n)}
    elif act_spec.dtype.is_floating_point:
        action = {"kind": "box", "shape": list(act_spec.shape[batch_dims:])}
    else:
        raise TypeError(f"unsupported action spec {type(act_spec).__name__}")
    # the env's own attributes (a TransformedEnv forwards them to its base env), so that an env
    # of the protocol that is itself a TransformedEnv (the gymnasium wrapper) is read right
    grid = getattr(env, "grid_shape", None)
    limit = getattr(env, "time_limit", None)
    return {
        "alphabet": list(alphabet),
        "position": {"shape": list(pos_spec.shape[batch_dims:]), "dtype": _dtype_name(pos_spec.dtype), "n": n_cells},
        "action": action,
        "grid_shape": list(grid) if grid is not None else None,
        "time_limit": int(limit) if limit is not None else None,
    }


@dataclass(frozen=True)
class DatasetSummary:
    """Counts of a dataset: episodes by how they ended, steps, and the label histogram.

    Example:
        >>> from torchrl_automaton.data import DatasetSummary
        >>> s = DatasetSummary(episodes=3, steps=30, successes=1, failures=1, timeouts=1,
        ...                    explorer_episodes=2, label_histogram={"none": 28, "key": 2})
        >>> s.mean_length, DatasetSummary.from_dict(s.to_dict()) == s
        (10.0, True)
    """

    episodes: int
    steps: int
    successes: int
    failures: int
    timeouts: int
    explorer_episodes: int
    label_histogram: dict[str, int] = field(default_factory=dict)

    @property
    def mean_length(self) -> float:
        """Mean episode length in steps."""
        return self.steps / self.episodes if self.episodes else 0.0

    def to_dict(self) -> dict[str, Any]:
        """Plain dict (what ``summary.json`` holds)."""
        return asdict(self) | {"mean_length": self.mean_length}

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> DatasetSummary:
        """Inverse of :meth:`to_dict`."""
        keys = ("episodes", "steps", "successes", "failures", "timeouts", "explorer_episodes", "label_histogram")
        return cls(**{k: data[k] for k in keys})

    def __str__(self) -> str:
        pct = lambda n: f"{100.0 * n / self.episodes:5.1f} %" if self.episodes else "  –"  # noqa: E731
        lines = [
            f"episodes   {self.episodes:>10,}   (explorer {self.explorer_episodes:,})",
            f"steps      {self.steps:>10,}   (mean length {self.mean_length:.1f})",
            f"successes  {self.successes:>10,}   {pct(self.successes)}",
            f"failures   {self.failures:>10,}   {pct(self.failures)}",
            f"time-outs  {self.timeouts:>10,}   {pct(self.timeouts)}",
            "labels     " + ", ".join(f"{name} {count:,}" for name, count in self.label_histogram.items()),
        ]
        return "\n".join(lines)


def _file_digests(root: Path) -> dict[str, dict[str, Any]]:
    out = {}
    for file in sorted(p for p in root.rglob("*") if p.is_file()):
        digest = hashlib.sha256()
        with open(file, "rb") as handle:
            for block in iter(lambda: handle.read(1 << 20), b""):
                digest.update(block)
        out[file.relative_to(root).as_posix()] = {"bytes": file.stat().st_size, "sha256": digest.hexdigest()}
    return out


def _check_files(root: Path, expected: Mapping[str, Mapping[str, Any]], verify: bool) -> None:
    if not isinstance(expected, Mapping) or not expected:
        raise ValueError(f"corrupt dataset metadata in {root.parent}: no file table")
    meta = root.parent / "meta.json"
    # Every entry is checked before any file is looked at: a name must stay inside data/.
    for name, info in expected.items():
        if not isinstance(info, Mapping):
            raise ValueError(f"corrupt dataset metadata {meta}: file entry {name!r} must be an object "
                             f"{{'bytes': …, 'sha256': …}}, got {type(info).__name__} {info!r:.80}")
        parts = PurePosixPath(name).parts
        if not name or "\\" in name or PurePosixPath(name).is_absolute() or any(p in ("..", ".") for p in parts):
            raise ValueError(f"corrupt dataset metadata {meta}: file entry {name!r} is not a relative path inside "
                             "the dataset's data/ folder")
    for name, info in expected.items():
        file = root / name
        if not file.is_file():
            raise ValueError(f"corrupt dataset {root.parent}: file data/{name} is missing")
        size = file.stat().st_size
        if size != info.get("bytes"):
            raise ValueError(f"corrupt dataset {root.parent}: data/{name} has {size} bytes, "
                             f"expected {info.get('bytes')}")
    if verify:
        actual = _file_digests(root)
        for name, info in expected.items():
            if actual[name]["sha256"] != info.get("sha256"):
                raise ValueError(f"corrupt dataset {root.parent}: data/{name} fails its SHA-256 check")


def _require(td: TensorDictBase, key, what: str) -> torch.Tensor:
    value = td.get(key, None)
    if value is None:
        raise ValueError(f"{what} has no {key!r} entry")
    return value


class OfflineDataset:
    """Labelled episodes of one env (see the module docstring for the layout).

    Build one with :func:`~torchrl_automaton.data.collect` or :meth:`load`; the constructor
    validates the tensors against each other and against ``meta``.

    Args:
        steps: TensorDict ``[num_steps]``.
        episodes: TensorDict ``[num_episodes]``.
        meta: the :func:`env_signature` of the source env plus ``env``, ``role``, ``seed`` and
            ``behaviour``.

    Example:
        >>> import tempfile
        >>> from torchrl_automaton.automata import rpni
        >>> from torchrl_automaton.data import OfflineDataset, collect_dataset
        >>> data = collect_dataset("dungeon_quest", "teacher", num_episodes=64, batch_size=32, seed=0)
        >>> len(data), data.alphabet[1], data.steps["label"].dtype
        (64, 'key', torch.int64)
        >>> with tempfile.TemporaryDirectory() as tmp:
        ...     data.save(f"{tmp}/d")
        ...     again = OfflineDataset.load(f"{tmp}/d")
        ...     same = bool((again.steps["position"] == data.steps["position"]).all())
        >>> same
        True
        >>> dfa = rpni(data.traces(), alphabet_size=len(data.alphabet))
    """

    def __init__(self, steps: TensorDictBase, episodes: TensorDictBase, meta: Mapping[str, Any]) -> None:
        if not isinstance(steps, TensorDictBase) or not isinstance(episodes, TensorDictBase):
            raise TypeError("steps and episodes must be TensorDicts")
        if steps.batch_dims != 1 or episodes.batch_dims != 1:
            raise ValueError(f"steps and episodes must be 1-d TensorDicts, got batch sizes "
                             f"{tuple(steps.batch_size)} and {tuple(episodes.batch_size)}")
        self.steps, self.episodes, self.meta = steps, episodes, dict(meta)
        self._validate()

    # ------------------------------------------------------------------ validation
    def _validate(self) -> None:
        meta = self.meta
        for key in ("alphabet", "position", "action"):
            if key not in meta:
                raise ValueError(f"dataset metadata has no {key!r} entry")
        num_steps, num_episodes = self.steps.batch_size[0], self.episodes.batch_size[0]
        start = _require(self.episodes, "start", "episodes")
        length = _require(self.episodes, "length", "episodes")
        end = _require(self.episodes, "end", "episodes")
        _require(self.episodes, "explorer", "episodes")
        for name, t in (("start", start), ("length", length), ("end", end)):
            if t.dtype != torch.long:
                raise ValueError(f"episodes[{name!r}] must be int64, got {t.dtype}")
        if num_episodes == 0:
            raise ValueError("a dataset needs at least one episode")
        if bool((length < 1).any()):
            raise ValueError("every episode must have at least one step (episodes['length'] >= 1)")
        if int(length.sum()) != num_steps:
            raise ValueError(f"episode lengths sum to {int(length.sum())} but there are {num_steps} steps")
        if not torch.equal(start, torch.cumsum(length, 0) - length):
            raise ValueError("episodes['start'] must be the running offsets of episodes['length']")
        if bool(((end < 0) | (end > int(max(EpisodeEnd)))).any()):
            raise ValueError(f"episodes['end'] must hold EpisodeEnd values 0..{int(max(EpisodeEnd))}")
        label = _require(self.steps, "label", "steps")
        if label.dtype != torch.long or label.shape != (num_steps,):
            raise ValueError(f"steps['label'] must be int64 [{num_steps}], got {label.dtype} {tuple(label.shape)}")
        sigma = len(meta["alphabet"])
        if num_steps and (int(label.min()) < 0 or int(label.max()) >= sigma):
            raise ValueError(f"labels must lie in [0, {sigma}) (the alphabet {tuple(meta['alphabet'])}), "
                             f"got [{int(label.min())}, {int(label.max())}]")
        pos_meta = meta["position"]
        dtype = _DTYPES.get(pos_meta.get("dtype"))
        for key in ("position", ("next", "position")):
            pos = _require(self.steps, key, "steps")
            if pos.dtype != dtype or list(pos.shape[1:]) != list(pos_meta["shape"]):
                raise ValueError(f"steps[{key!r}] is {pos.dtype} {tuple(pos.shape[1:])} per step but the metadata "
                                 f"says {pos_meta['dtype']} {tuple(pos_meta['shape'])}")
            n = pos_meta.get("n")
            if n is not None and num_steps and (int(pos.min()) < 0 or int(pos.max()) >= n):
                raise ValueError(f"steps[{key!r}] must lie in [0, {n}) (cells), "
                                 f"got [{int(pos.min())}, {int(pos.max())}]")
        action = _require(self.steps, "action", "steps")
        act_meta = meta["action"]
        if act_meta.get("kind") == "discrete":
            if action.dtype != torch.long or action.ndim != 1:
                raise ValueError(f"discrete actions must be stored as int64 indices [M], got {action.dtype} "
                                 f"{tuple(action.shape)}")
            if num_steps and (int(action.min()) < 0 or int(action.max()) >= act_meta["n"]):
                raise ValueError(f"action indices must lie in [0, {act_meta['n']})")
        elif act_meta.get("kind") == "box":
            if not action.is_floating_point() or list(action.shape[1:]) != list(act_meta["shape"]):
                raise ValueError(f"box actions must be float {tuple(act_meta['shape'])} per step, got "
                                 f"{action.dtype} {tuple(action.shape[1:])}")
        else:
            raise ValueError(f"metadata action kind must be 'discrete' or 'box', got {act_meta.get('kind')!r}")

    # ------------------------------------------------------------------ views
    def __len__(self) -> int:
        return self.num_episodes

    def __repr__(self) -> str:
        return (f"OfflineDataset(env={self.meta.get('env')!r}, role={self.meta.get('role')!r}, "
                f"episodes={self.num_episodes}, steps={self.num_steps})")

    @property
    def num_episodes(self) -> int:
        """Number of episodes."""
        return int(self.episodes.batch_size[0])

    @property
    def num_steps(self) -> int:
        """Number of transitions over all episodes."""
        return int(self.steps.batch_size[0])

    @property
    def alphabet(self) -> tuple[str, ...]:
        """Event names of the source env; index 0 is ``"none"``."""
        return tuple(self.meta["alphabet"])

    @property
    def lengths(self) -> torch.Tensor:
        """Long ``[num_episodes]`` episode lengths."""
        return self.episodes["length"]

    @property
    def ends(self) -> torch.Tensor:
        """Long ``[num_episodes]`` :class:`~torchrl_automaton.automata.EpisodeEnd` of every episode."""
        return self.episodes["end"]

    def episode_ids(self) -> torch.Tensor:
        """Long ``[num_steps]``: the episode each step belongs to."""
        return torch.repeat_interleave(torch.arange(self.num_episodes), self.lengths.as_subclass(torch.Tensor))

    def episode(self, index: int) -> TensorDictBase:
        """The steps of one episode, a TensorDict ``[length]``."""
        if isinstance(index, bool) or not isinstance(index, int):
            raise TypeError(f"episode index must be an int, got {type(index).__name__}")
        if not -self.num_episodes <= index < self.num_episodes:
            raise ValueError(f"episode index must lie in [0, {self.num_episodes}), got {index}")
        start, length = int(self.episodes["start"][index]), int(self.episodes["length"][index])
        return self.steps[start:start + length]

    def start_positions(self) -> torch.Tensor:
        """The position every episode started from (its first step's ``position``)."""
        return self.steps["position"][self.episodes["start"]]

    def padded(self, key: str | tuple[str, ...] = "label", fill: float = 0) -> torch.Tensor:
        """Entry ``key`` as ``[num_episodes, max_length, ...]``, ``fill`` past each episode's end."""
        values = self.steps.get(key)
        horizon = int(self.lengths.max())
        t = torch.arange(horizon)
        inside = t < self.lengths.unsqueeze(1)
        index = (self.episodes["start"].unsqueeze(1) + t).clamp_max(max(self.num_steps - 1, 0))
        out = values.as_subclass(torch.Tensor)[index]
        mask = inside.reshape(*inside.shape, *([1] * (out.ndim - 2)))
        return torch.where(mask, out, torch.as_tensor(fill, dtype=out.dtype))

    def traces(self, collapse_repeats: bool = False) -> list[tuple[list[int], list[int]]]:
        """RPNI samples, one per episode (:func:`~torchrl_automaton.automata.episode_traces`)."""
        return episode_traces(self.padded("label"), self.lengths.as_subclass(torch.Tensor).clone(),
                              self.ends.as_subclass(torch.Tensor).clone(), collapse_repeats=collapse_repeats)

    def summary(self) -> DatasetSummary:
        """Episode and label counts."""
        ends = self.ends.as_subclass(torch.Tensor)
        hist = torch.bincount(self.steps["label"].as_subclass(torch.Tensor), minlength=len(self.alphabet))
        return DatasetSummary(
            episodes=self.num_episodes,
            steps=self.num_steps,
            successes=int((ends == EpisodeEnd.SUCCESS).sum()),
            failures=int((ends == EpisodeEnd.FAILURE).sum()),
            timeouts=int((ends == EpisodeEnd.TIMEOUT).sum()),
            explorer_episodes=int(self.episodes["explorer"].sum()),
            label_histogram={name: int(c) for name, c in zip(self.alphabet, hist.tolist())},
        )

    @classmethod
    def joined(cls, datasets: Sequence[OfflineDataset]) -> OfflineDataset:
        """The episodes of ``datasets`` (of one env: the same signature) one after the other; the
        metadata is the first's, with ``seeds`` listing every part's ``seed``.

        Example:
            >>> from torchrl_automaton.data import OfflineDataset, collect_dataset
            >>> a, b = (collect_dataset("dungeon_quest", num_episodes=3, batch_size=3, seed=s) for s in (0, 1))
            >>> both = OfflineDataset.joined([a, b])
            >>> both.num_episodes, both.num_steps == a.num_steps + b.num_steps, both.meta["seeds"]
            (6, True, [0, 1])
        """
        datasets = list(datasets)
        if not datasets or not all(isinstance(d, OfflineDataset) for d in datasets):
            raise TypeError("joined needs a non-empty sequence of OfflineDatasets")
        signature = lambda d: {k: v for k, v in d.meta.items() if k not in ("seed", "seeds")}  # noqa: E731
        if any(signature(d) != signature(datasets[0]) for d in datasets[1:]):
            raise ValueError("the datasets were collected in different envs or ways (their metadata differ beyond "
                             "the seed): they cannot be joined")
        steps = torch.cat([d.steps for d in datasets])
        lengths = torch.cat([d.lengths for d in datasets])
        episodes = torch.cat([d.episodes for d in datasets])
        episodes.set("start", torch.cumsum(lengths, 0) - lengths)
        meta = dict(datasets[0].meta) | {"seeds": [d.meta.get("seed") for d in datasets]}
        return cls(steps, episodes, meta)

    # ------------------------------------------------------------------ env compatibility
    def check_env(self, env: EnvBase) -> None:
        """Raise ``ValueError`` naming the first difference between the dataset and ``env``
        (alphabet, position format, action format, grid shape)."""
        theirs = env_signature(env)
        name = f"the env {getattr(env, 'name', type(env).__name__)!r}"
        if tuple(theirs["alphabet"]) != self.alphabet:
            raise ValueError(f"dataset alphabet {self.alphabet} does not match {name}'s {tuple(theirs['alphabet'])}")
        for key in ("position", "action", "grid_shape"):
            if theirs[key] != self.meta.get(key):
                raise ValueError(f"dataset {key} {self.meta.get(key)} does not match {name}'s {theirs[key]}")

    # ------------------------------------------------------------------ disk
    def save(self, path: str | os.PathLike) -> None:
        """Write the dataset folder ``path`` (replacing a dataset already there).

        A non-empty folder that is not a dataset is refused with ``ValueError``. The free space is
        checked first (a full disk under a memory-mapped write would kill the process with
        SIGBUS); an ``OSError`` names the path, and the temporary folder is removed on every
        failure. Files and folders get the modes the umask allows.
        """
        path = Path(path)
        if path.exists():
            if not path.is_dir():
                raise ValueError(f"dataset path {path} exists and is not a folder")
            if any(path.iterdir()) and not (path / "meta.json").is_file():
                raise ValueError(f"dataset path {path} is a non-empty folder that holds no dataset; "
                                 "refusing to replace it")
        data = TensorDict({"steps": self.steps, "episodes": self.episodes}, batch_size=[])
        what = f"the dataset ({self.num_episodes} episodes)"
        try:
            path.parent.mkdir(parents=True, exist_ok=True)
        except OSError as err:
            raise io_error(err, path, what) from err
        # A full disk under a memory-mapped write is a SIGBUS, not an OSError: check first
        # (the tensors' bytes, tensordict's per-file metadata and the JSON files).
        nbytes = sum(t.numel() * t.element_size() for t in data.values(True, True))
        ensure_free_space(path.parent, nbytes + 4096 * (len(data.keys(True, True)) + 16), what)
        try:
            tmp = Path(tempfile.mkdtemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp"))
        except OSError as err:
            raise io_error(err, path, what) from err
        try:
            os.chmod(tmp, dir_mode())
            data.memmap(tmp / "data", num_threads=0)
            files = _file_digests(tmp / "data")
            write_atomic(tmp / "summary.json", json.dumps(self.summary().to_dict(), indent=2).encode())
            meta = {"format": FORMAT, "version": FORMAT_VERSION} | self.meta | {"files": files}
            write_atomic(tmp / "meta.json", json.dumps(meta, indent=2).encode())
            old = None
            if path.exists():
                old = Path(tempfile.mkdtemp(dir=path.parent, prefix=f".{path.name}.", suffix=".old"))
                os.replace(path, old / "previous")
            os.replace(tmp, path)
            if old is not None:
                shutil.rmtree(old, ignore_errors=True)
        except BaseException as err:
            shutil.rmtree(tmp, ignore_errors=True)
            if isinstance(err, OSError):
                raise io_error(err, path, what) from err
            raise

    @classmethod
    def load(cls, path: str | os.PathLike, env: EnvBase | None = None, verify: bool = True) -> OfflineDataset:
        """Map a saved dataset (no copy into memory); with ``env``, also :meth:`check_env`.

        Raises ``ValueError`` naming what is wrong: a missing folder or ``meta.json``, another
        format or version, a missing or resized file, a failed checksum (``verify=False``
        skips hashing, not the size check), inconsistent tensors, a pickled entry (refused:
        loading it could run code; ``meta.json`` is not protected by the checksums, so they
        are no defence against a planted one), or a mismatch with ``env``.
        """
        path = Path(path)
        meta_path = path / "meta.json"
        if not path.is_dir():
            raise ValueError(f"no dataset folder at {path}")
        if not meta_path.is_file():
            raise ValueError(f"{path} is not an offline dataset: it has no meta.json")
        try:
            meta = json_load_safe(meta_path, "dataset metadata")
        except ValueError as err:
            raise ValueError(f"corrupt dataset metadata {meta_path}: {err}") from err
        if not isinstance(meta, dict) or meta.get("format") != FORMAT:
            raise ValueError(f"{meta_path} is not offline dataset metadata (format {FORMAT!r} expected)")
        if meta.get("version") != FORMAT_VERSION:
            raise ValueError(f"dataset {path} has format version {meta.get('version')!r}; this library reads "
                             f"version {FORMAT_VERSION}")
        _check_files(path / "data", meta.get("files"), verify)
        try:
            # Pickles refused: a pickled entry planted among the tensors would run code.
            data = TensorDict.load_memmap(path / "data", allow_pickle=False)
            steps, episodes = data["steps"], data["episodes"]
        except Exception as err:  # any read failure means the files are damaged
            raise ValueError(f"corrupt dataset tensors under {path / 'data'}: {type(err).__name__}: {err}") from err
        meta = {k: v for k, v in meta.items() if k not in ("format", "version", "files")}
        try:
            dataset = cls(steps, episodes, meta)
        except ValueError as err:
            raise ValueError(f"corrupt dataset {path}: {err}") from err
        if env is not None:
            dataset.check_env(env)
        return dataset
