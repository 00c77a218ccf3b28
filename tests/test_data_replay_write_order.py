"""The order of the replay's disk calls behind an acknowledgement: every file the replay acknowledges is written to
a temporary name, fsynced, renamed over its final name, and its folder fsynced, all before the insert returns (the
return is what replay_node answers ``ok`` from). A kill -9 test cannot see a missing fsync (the page cache survives
the process), nor a manifest written in place (its pause points sit after complete writes), so these tests record
the calls themselves: ``os.fsync`` (resolved to the file or folder it syncs through /proc/self/fd), ``os.replace`` /
``os.rename``, and every open of a file for writing."""

from __future__ import annotations

import builtins
import io
import os
from pathlib import Path

import pytest

from robohorizon_nodes.data.replay_chunks import ChunkedInserts, episode_key
from robohorizon_nodes.data.replay_storage import MANIFEST, TEST_PAUSE_ENV
from tests.test_data_replay import make_episode, open_replay
from tests.test_data_replay_chunks import chunks_of, insert

_WRITE_FLAGS = os.O_WRONLY | os.O_RDWR | os.O_CREAT | os.O_TRUNC | os.O_APPEND


class DiskCalls:
    """Every fsync, rename and open-for-writing in call order, as (kind, path[, destination]) with real paths;
    ``mark(label)`` adds an ("ack", label) entry where the caller received an acknowledgement."""

    def __init__(self, monkeypatch):
        self.calls: list[tuple] = []
        real_fsync, real_replace, real_rename = os.fsync, os.replace, os.rename
        real_open, real_os_open = builtins.open, os.open

        def fsync(fd):
            self.calls.append(("fsync", os.path.realpath(os.readlink(f"/proc/self/fd/{fd}"))))
            return real_fsync(fd)

        def replace(src, dst, *args, **kwargs):
            self.calls.append(("rename", _real(src), _real(dst)))
            return real_replace(src, dst, *args, **kwargs)

        def rename(src, dst, *args, **kwargs):
            self.calls.append(("rename", _real(src), _real(dst)))
            return real_rename(src, dst, *args, **kwargs)

        def open_(file, mode="r", *args, **kwargs):
            if isinstance(file, (str, bytes, os.PathLike)) and any(c in mode for c in "wax+"):
                self.calls.append(("open_write", _real(file)))
            return real_open(file, mode, *args, **kwargs)

        def os_open(path, flags, *args, **kwargs):
            if flags & _WRITE_FLAGS:
                self.calls.append(("open_write", _real(path)))
            return real_os_open(path, flags, *args, **kwargs)

        monkeypatch.setattr(os, "fsync", fsync)
        monkeypatch.setattr(os, "replace", replace)
        monkeypatch.setattr(os, "rename", rename)
        monkeypatch.setattr(builtins, "open", open_)
        monkeypatch.setattr(io, "open", open_)          # pathlib's Path.open / write_bytes call io.open
        monkeypatch.setattr(os, "open", os_open)

    def mark(self, label: str) -> None:
        self.calls.append(("ack", label))

    def ack_index(self, label: str) -> int:
        return self.calls.index(("ack", label))

    def assert_durable_before(self, path: Path, ack: str) -> None:
        """``path`` reached its final name by a rename of a temporary file that was fsynced after it was last
        opened for writing, its folder was fsynced after that rename, both before the acknowledgement ``ack``; and
        ``path`` itself was never opened for writing (an in-place write can be torn by a crash)."""
        path, end = _real(path), self.ack_index(ack)
        before = self.calls[:end]
        in_place = [i for i, c in enumerate(self.calls) if c == ("open_write", path)]
        assert not in_place, f"{path} was opened for writing in place (calls {in_place}), not replaced by a rename"
        renames = [i for i, c in enumerate(before) if c[0] == "rename" and c[2] == path]
        assert renames, f"{path} was never renamed into place before the acknowledgement {ack!r}"
        for at, until in zip(renames, renames[1:] + [end]):
            tmp = before[at][1]
            opened = [i for i, c in enumerate(before[:at]) if c == ("open_write", tmp)]
            written_from = opened[-1] if opened else 0
            assert ("fsync", tmp) in before[written_from:at], \
                f"{tmp} was renamed over {path} without an fsync after it was written (an ack would not be durable)"
            assert ("fsync", str(Path(path).parent)) in before[at + 1:until], \
                f"the folder of {path} was not fsynced after its rename (call {at}), before the acknowledgement {ack!r}"


def _real(path) -> str:
    return os.path.realpath(os.fsdecode(path))


@pytest.fixture
def disk(monkeypatch):
    monkeypatch.delenv(TEST_PAUSE_ENV, raising=False)   # the crash-test hook fsyncs on its own: keep it out
    return DiskCalls(monkeypatch)


def test_a_staged_chunk_is_fsynced_renamed_and_its_folder_fsynced_before_it_is_acknowledged(tmp_path, disk):
    inserts = ChunkedInserts(open_replay(tmp_path))
    (i0, c0, last0), (i1, c1, last1), _ = chunks_of(make_episode(12, tag=1))
    for index, chunk, last in ((i0, c0, last0), (i1, c1, last1)):
        assert insert(inserts, chunk, index, last).status == "staged"
        disk.mark(f"chunk {index}")
    for index in (i0, i1):
        staged = inserts.replay.storage.staging_path(f'["a0", 7, {index}]')
        assert staged.is_file()
        disk.assert_durable_before(staged, f"chunk {index}")


def test_a_committed_episodes_files_then_its_manifest_are_durable_before_the_last_chunk_is_acknowledged(
        tmp_path, disk):
    inserts = ChunkedInserts(open_replay(tmp_path))
    chunks = chunks_of(make_episode(12, tag=2))
    for index, chunk, last in chunks:
        result = insert(inserts, chunk, index, last)
        disk.mark(f"chunk {index}")
    assert result.status == "committed"
    storage = inserts.replay.storage
    entry = storage.find(episode_key("a0", 7))
    manifest = _real(tmp_path / MANIFEST)
    last_ack = f"chunk {chunks[-1][0]}"
    for kind in entry["files"]:
        disk.assert_durable_before(storage.path(entry, kind), last_ack)
    disk.assert_durable_before(tmp_path / MANIFEST, last_ack)
    manifest_rename = max(i for i, c in enumerate(disk.calls) if c[0] == "rename" and c[2] == manifest)
    for kind in entry["files"]:     # the manifest lists only files that are already durable
        chunk_dir = ("fsync", str(Path(_real(storage.path(entry, kind))).parent))
        assert chunk_dir in disk.calls[:manifest_rename], f"{kind} file's folder not fsynced before the manifest"


def test_a_whole_episode_insert_is_durable_before_it_returns(tmp_path, disk):
    replay = open_replay(tmp_path)
    key = replay.insert(make_episode(9, tag=3), demo=False, key="whole")
    disk.mark("insert")
    entry = replay.storage.find(key)
    for kind in entry["files"]:
        disk.assert_durable_before(replay.storage.path(entry, kind), "insert")
    disk.assert_durable_before(tmp_path / MANIFEST, "insert")


def test_the_manifest_is_only_ever_replaced_by_rename_never_written_in_place(tmp_path, disk):
    """Every manifest write: the first one of a new root, a commit, and the durable drop of a stale chunk (actor
    a0's episode 0, superseded when its episode 1 commits)."""
    inserts = ChunkedInserts(open_replay(tmp_path))
    disk.mark("created")
    # Held open so its inode stays allocated: a freed inode number is reused by the next new file, and the
    # comparison below would then see "the same file" where a rename replaced it.
    first = open(tmp_path / MANIFEST, "rb")
    first_bytes = first.read()
    inode = os.fstat(first.fileno()).st_ino
    insert(inserts, chunks_of(make_episode(12, tag=5))[0][1], 0, False, episode=0)
    for index, chunk, last in chunks_of(make_episode(12, tag=4)):
        insert(inserts, chunk, index, last, episode=1)
    disk.mark("committed and dropped")
    assert len(inserts.replay) == 1 and inserts.dropped_chunks == 1 and inserts.staged_chunks == 0
    assert os.stat(tmp_path / MANIFEST).st_ino != inode      # a new file took the name
    first.seek(0)
    assert first.read() == first_bytes                       # and the old one was never written in place
    first.close()
    manifest = _real(tmp_path / MANIFEST)
    renames = [i for i, c in enumerate(disk.calls) if c[0] == "rename" and c[2] == manifest]
    assert len(renames) == 3, disk.calls                     # created, committed, dropped: each its own replace
    for ack in ("created", "committed and dropped"):
        disk.assert_durable_before(tmp_path / MANIFEST, ack)
