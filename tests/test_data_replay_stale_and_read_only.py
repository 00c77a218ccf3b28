"""Two replay guarantees: staged chunks of an episode that can never complete are dropped -- durably,
logged, counted -- while an episode a spool will still resend is kept (data/replay_chunks.py, "Stale staged
chunks"); and a replay opened without an encoder writes nothing, not even ``staging/`` (data/replay_storage.py,
"Read-only")."""

import os
import shlex
import shutil
import stat
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from robohorizon_nodes.data.replay import Replay
from robohorizon_nodes.data.replay_chunks import ChunkedInserts, episode_key
from robohorizon_nodes.data.replay_storage import ReplayStorageError
from robohorizon_nodes.graph.chunk_spool import ChunkSpool
from robohorizon_nodes.sense.keyframes import KeyHorizonSegmenter
from tests.test_data_replay import MAX_DELTA_M, cfg, make_episode, open_replay
from tests.test_data_replay_chunks import chunks_of, disk_state, insert

ROOT = Path(__file__).resolve().parents[1]


def staged_files(root):
    return sorted(p.name for p in (root / "staging").iterdir())


# ---- stale staged chunks ---------------------------------------------------------------------------------------
def test_an_episode_superseded_by_the_same_actors_committed_newer_one_is_dropped_durably_logged_and_counted(
        tmp_path):
    logged = []
    inserts = ChunkedInserts(open_replay(tmp_path), log=logged.append)
    (i0, c0, _), (i1, c1, _), (i2, c2, l2) = chunks_of(make_episode(12, tag=1))
    insert(inserts, c0, i0, False, episode=7)   # episode 7: its last chunk never comes (actor killed mid-ship)
    insert(inserts, c1, i1, False, episode=7)
    other = chunks_of(make_episode(12, tag=2))
    for index, chunk, last in other[:2]:       # another actor's unfinished episode: not this actor's business
        insert(inserts, chunk, index, last, actor="a1", episode=3)
    for index, chunk, last in chunks_of(make_episode(12, tag=3)):
        result = insert(inserts, chunk, index, last, episode=8)
    assert result.status == "committed"
    assert inserts.staged_chunks == 2 and inserts.dropped_chunks == 2 and len(staged_files(tmp_path)) == 2
    assert len(logged) == 1 and "episode [\"a0\", 7]" in logged[0] and "episode 8 is committed" in logged[0]
    before = disk_state(tmp_path)
    with pytest.raises(ValueError, match="can never complete"):   # the chunk a spool would have sent first
        insert(inserts, c2, i2, l2, episode=7)
    assert disk_state(tmp_path) == before
    reopened = ChunkedInserts(open_replay(tmp_path), log=logged.append)
    assert reopened.dropped_chunks == 2 and reopened.staged_chunks == 2 and len(logged) == 1  # counted once
    assert reopened.storage.staged_episodes_dropped == 1
    for index, chunk, last in other[2:]:
        assert insert(reopened, chunk, index, last, actor="a1", episode=3).status == "committed"
    assert episode_key("a0", 7) not in reopened.replay and len(reopened.replay) == 2


def test_a_drop_torn_between_manifest_and_files_is_finished_on_reopen_and_counted_once(tmp_path):
    inserts = ChunkedInserts(open_replay(tmp_path), log=lambda line: None)
    (_, c0, _), _, _ = chunks_of(make_episode(12, tag=1))
    insert(inserts, c0, 0, False, episode=7)
    kept = {p.name: p.read_bytes() for p in (tmp_path / "staging").iterdir()}
    for index, chunk, last in chunks_of(make_episode(12, tag=2)):
        insert(inserts, chunk, index, last, episode=8)
    assert staged_files(tmp_path) == []
    for name, data in kept.items():            # as if killed after the manifest replace, before the unlink
        (tmp_path / "staging" / name).write_bytes(data)
    reopened = ChunkedInserts(open_replay(tmp_path), log=lambda line: None)
    assert staged_files(tmp_path) == [] and reopened.staged_chunks == 0 and reopened.dropped_chunks == 1


def test_what_a_restarted_actors_spool_resends_in_order_is_never_dropped_and_commits(tmp_path):
    """An actor acked 7/0 and 7/1, then both it and the replay died; the spool still holds 7/2 and episode 8.
    Resent in spool order (ros/chunk_sender.py: oldest first, one at a time), every episode commits."""
    spool = ChunkSpool(tmp_path / "spool", max_bytes=1 << 30, max_chunks=100)
    episodes = {7: make_episode(12, tag=1), 8: make_episode(12, tag=2)}
    chunks = {f"a0/{eid}/{i}": (eid, i, c, last) for eid, ep in episodes.items() for i, c, last in chunks_of(ep)}
    for key in chunks:
        spool.put(key, key.encode())
    inserts = ChunkedInserts(open_replay(tmp_path / "replay"), log=pytest.fail)
    for key in spool.pending()[:2]:
        eid, i, c, last = chunks[key]
        insert(inserts, c, i, last, episode=eid)
        spool.ack(key)
    del inserts, spool
    inserts = ChunkedInserts(open_replay(tmp_path / "replay", stale_staged_after_chunks=1), log=pytest.fail)
    spool = ChunkSpool(tmp_path / "spool", max_bytes=1 << 30, max_chunks=100)
    for key in spool.pending():
        eid, i, c, last = chunks[spool.read(key).decode()]
        insert(inserts, c, i, last, episode=eid)
        spool.ack(key)
    assert len(inserts.replay) == 2 and inserts.staged_chunks == 0 and inserts.dropped_chunks == 0


def test_an_episode_idle_past_stale_staged_after_chunks_is_dropped_and_the_count_restarts_at_open(tmp_path):
    logged = []
    inserts = ChunkedInserts(open_replay(tmp_path, stale_staged_after_chunks=3), log=logged.append)
    (_, c0, _), _, _ = chunks_of(make_episode(12, tag=1))
    insert(inserts, c0, 0, False, actor="gone", episode=1)   # an actor that never comes back
    first, second = chunks_of(make_episode(12, tag=2)), chunks_of(make_episode(12, tag=3))
    for index, chunk, last in first:                          # 3 chunks of others since: not more than 3
        insert(inserts, chunk, index, last, actor="a1", episode=1)
    assert inserts.staged_chunks == 1 and logged == []
    del inserts                                               # the count restarts at open
    inserts = ChunkedInserts(open_replay(tmp_path, stale_staged_after_chunks=3), log=logged.append)
    insert(inserts, second[0][1], 0, False, actor="a1", episode=2)
    insert(inserts, first[0][1], 0, False, actor="a2", episode=1)
    insert(inserts, first[1][1], 1, False, actor="a2", episode=1)
    assert inserts.staged_chunks == 4 and logged == []
    insert(inserts, second[1][1], 1, False, actor="a1", episode=2)  # the 4th since open: "gone" is dropped
    assert inserts.staged_chunks == 4 and inserts.dropped_chunks == 1 and len(logged) == 1
    assert '["gone", 1]' in logged[0] and "stale_staged_after_chunks 3" in logged[0]
    insert(inserts, second[0][1], 0, False, actor="a3", episode=1)
    insert(inserts, second[1][1], 1, False, actor="a3", episode=1)  # a1's episode: 5 since its first chunk, 2
    assert inserts.staged_chunks == 6 and inserts.dropped_chunks == 1  # since its last -- a live sender's, kept
    with pytest.raises(ValueError, match="can never complete.*no chunk of it"):
        insert(inserts, c0, 0, False, actor="gone", episode=1)
    never = ChunkedInserts(open_replay(tmp_path / "b", stale_staged_after_chunks=0), log=pytest.fail)
    insert(never, c0, 0, False, actor="gone", episode=1)
    for n, (index, chunk, last) in enumerate(first[:2] + second[:2]):
        insert(never, chunk, index, last, actor=f"a{n}", episode=1)     # none completes, none is dropped
    assert never.staged_chunks == 5


def test_stale_staged_after_chunks_must_not_be_negative(tmp_path):
    with pytest.raises(ValueError, match="stale_staged_after_chunks"):
        open_replay(tmp_path, stale_staged_after_chunks=-1)


# ---- read-only open --------------------------------------------------------------------------------------------
def tree(root: Path) -> dict[str, bytes | None]:
    """Every path under ``root`` -> its bytes (None for a folder) and mode."""
    return {str(p.relative_to(root)): (None if p.is_dir() else p.read_bytes(), stat.S_IMODE(p.stat().st_mode))
            for p in sorted(root.rglob("*"))}


def written_replay(root: Path) -> None:
    """A replay with a committed episode, a staged chunk, a torn temp file and an unlisted chunk file -- the last
    two are what a writable open removes."""
    inserts = ChunkedInserts(open_replay(root))
    for index, chunk, last in chunks_of(make_episode(12, tag=1)):
        insert(inserts, chunk, index, last, episode=1)
    (_, c0, _), _, _ = chunks_of(make_episode(12, tag=2))
    insert(inserts, c0, 0, False, episode=2)
    (root / "staging" / ".abc.npz.tmp9").write_bytes(b"torn")
    (root / "chunks" / "00000099.feat.npy").write_bytes(b"unlisted")


def test_a_replay_opened_without_an_encoder_changes_nothing_on_disk(tmp_path):
    root = tmp_path / "r"
    written_replay(root)
    before = tree(root)
    replay = Replay(root, cfg(), None, KeyHorizonSegmenter(), MAX_DELTA_M)
    batch = replay.sample(batch_size=2, seq_len=5, clean=True)
    assert batch["feat"].shape[:2] == (2, 5) and replay.num_steps() == 12
    with pytest.raises(ValueError, match="opened without one and cannot insert"):
        replay.insert(make_episode(5, tag=3), demo=False, key="x")
    with pytest.raises(ReplayStorageError, match="read-only"):      # even with features in hand
        replay.storage.append({"key": "x", "pool": "online", "length": 1}, np.zeros((3, 1, 4, 8), np.float16),
                              np.zeros((1, 1, 16, 16, 3), np.uint8), {})
    with pytest.raises(ValueError, match="read-only"):
        ChunkedInserts(replay)
    assert tree(root) == before
    shutil.rmtree(root / "staging")            # a replay that never staged anything: staging/ is not created
    before = tree(root)
    Replay(root, cfg(), None, KeyHorizonSegmenter(), MAX_DELTA_M).sample(batch_size=1, seq_len=3)
    assert tree(root) == before
    with pytest.raises(ReplayStorageError, match="no replay here"):
        Replay(tmp_path / "missing", cfg(), None, KeyHorizonSegmenter(), MAX_DELTA_M)
    assert not (tmp_path / "missing").exists()


def read_only_run(directory: Path, script: str) -> subprocess.CompletedProcess:
    """Run ``script`` with this interpreter in a private mount namespace where ``directory`` is bind-mounted
    read-only: the kernel refuses every write there (EROFS), to root too, while the checkout and its venv stay
    readable wherever the clone lives (a user dropped to nobody cannot read a clone in a private temp dir)."""
    d = shlex.quote(str(directory))
    shell = f"mount --bind {d} {d} && mount -o remount,bind,ro {d} {d} && exec \"$0\" -c \"$1\""
    return subprocess.run(["unshare", "--mount", "--propagation", "private", "sh", "-c", shell, sys.executable, script],
                          cwd=ROOT, capture_output=True, text=True, timeout=120)


def test_a_read_only_copy_opens_and_samples_where_the_filesystem_refuses_writes(tmp_path):
    """Runs as root in its own mount namespace (this machine's CI is root with unshare); it fails, not skips,
    where that is refused."""
    written_replay(tmp_path / "r")
    copy = tmp_path / "ro"
    shutil.copytree(tmp_path / "r", copy / "r")
    before = tree(copy)
    script = ("from robohorizon_nodes.data.replay import Replay\n"
              "from robohorizon_nodes.sense.keyframes import KeyHorizonSegmenter\n"
              "from tests.test_data_replay import MAX_DELTA_M, cfg\n"
              f"r = Replay({str(copy / 'r')!r}, cfg(), None, KeyHorizonSegmenter(), MAX_DELTA_M)\n"
              "b = r.sample(batch_size=2, seq_len=5)\n"
              "print('ok', r.num_steps(), b['feat'].shape)\n")
    out = read_only_run(copy, script)
    assert out.returncode == 0 and out.stdout.startswith("ok 12"), out.stderr[-2000:]
    assert tree(copy) == before
    writable = read_only_run(copy, script.replace(", None,", ", lambda x: x,"))   # an encoder: it would write
    assert writable.returncode != 0 and "Read-only file system" in writable.stderr, writable.stderr[-2000:]
    assert tree(copy) == before
