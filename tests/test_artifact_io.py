"""Artifact files on a disk that fails: a full disk gives an error naming the path and what was
being written, never a SIGBUS or a left-over temporary file; files get the modes the umask
allows; a DFA file that is a folder or binary gives a ``ValueError``."""

from __future__ import annotations

import errno
import os
import shutil
from collections import namedtuple

import pytest

from torchrl_automaton._atomic import write_atomic
from torchrl_automaton.automata import DFA
from torchrl_automaton.data import OfflineDataset, collect_dataset


@pytest.fixture(scope="module")
def dataset() -> OfflineDataset:
    return collect_dataset("dungeon_quest", "teacher", num_episodes=16, batch_size=16, seed=0)


def test_a_full_disk_before_a_memory_mapped_dataset_is_a_clear_error(dataset, tmp_path, monkeypatch):
    usage = namedtuple("usage", "total used free")
    monkeypatch.setattr(shutil, "disk_usage", lambda path: usage(2 << 20, 2 << 20, 1000))
    with pytest.raises(OSError, match=r"could not write the dataset \(16 episodes\) to .*needs [\d,]+ bytes and "
                                      r"the disk has 1,000 free") as info:
        dataset.save(tmp_path / "dataset")
    assert info.value.errno == errno.ENOSPC
    assert list(tmp_path.iterdir()) == []  # no folder, no temporary left


def test_a_write_that_fails_removes_its_temporary_and_names_the_file(dataset, tmp_path, monkeypatch):
    def full(fd, data):
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(os, "fsync", lambda fd: full(fd, b""))
    with pytest.raises(OSError, match=r"could not write the run record to .*run.json: the disk is full"):
        write_atomic(tmp_path / "run.json", b"{}", "the run record")
    with pytest.raises(OSError, match=r"could not write the dataset .*: the disk is full"):
        dataset.save(tmp_path / "dataset")  # its metadata is written atomically too
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("umask, file_mode, dir_mode", [(0o022, 0o644, 0o755), (0o077, 0o600, 0o700),
                                                         (0o002, 0o664, 0o775)])
def test_artifacts_get_the_modes_the_umask_allows(dataset, tmp_path, umask, file_mode, dir_mode):
    old = os.umask(umask)
    try:
        write_atomic(tmp_path / "a.json", b"{}")
        dataset.save(tmp_path / "dataset")
    finally:
        os.umask(old)
    assert (tmp_path / "a.json").stat().st_mode & 0o777 == file_mode
    assert (tmp_path / "dataset").stat().st_mode & 0o777 == dir_mode
    assert (tmp_path / "dataset" / "meta.json").stat().st_mode & 0o777 == file_mode


def test_dfa_load_of_a_folder_a_binary_or_a_missing_file_is_a_value_error(tmp_path):
    with pytest.raises(ValueError, match="is not a file"):
        DFA.load(tmp_path)
    (tmp_path / "dfa.json").write_bytes(b"\x80\x04\x95binary")
    with pytest.raises(ValueError, match="not readable JSON text"):
        DFA.load(tmp_path / "dfa.json")
    with pytest.raises(ValueError, match="does not exist"):
        DFA.load(tmp_path / "none.json")
    (tmp_path / "dfa.json").write_text("{}")
    with pytest.raises(ValueError, match=r"dfa.json.*field 'format'"):
        DFA.load(tmp_path / "dfa.json")
