"""Chunked inserts into the replay core (data/replay_chunks.py) and the samples-per-insert limiter
(data/rate_limiter.py): assembly in index order, idempotence, conflicts, durability of staged chunks across a
reopen, a crash between the last chunk and the manifest, Reverb's limiter semantics."""

import dataclasses

import numpy as np
import pytest

from robohorizon_nodes.data.episode import Episode
from robohorizon_nodes.data.rate_limiter import SampleToInsertRatio
from robohorizon_nodes.data.replay_chunks import ChunkedInserts, episode_key
from robohorizon_nodes.data.replay_storage import MANIFEST
from tests.test_data_replay import make_episode, open_replay


def piece(ep: Episode, start: int, stop: int, **changes) -> Episode:
    """Steps [start, stop) of ``ep`` as an Episode (a chunk as the actor sends it)."""
    fields = {f.name: getattr(ep, f.name) for f in dataclasses.fields(ep)}
    fields.update({name: arr[start:stop].copy() for name, arr in ep.arrays().items()})
    fields.update(changes)
    return Episode(**fields)


def chunks_of(ep: Episode, bounds=(0, 4, 9, 12)):
    return [(i, piece(ep, a, b), i == len(bounds) - 2) for i, (a, b) in enumerate(zip(bounds[:-1], bounds[1:]))]


def insert(inserts: ChunkedInserts, chunk: Episode, index: int, last: bool, actor="a0", episode=7, demo=False):
    return inserts.insert(chunk, actor_id=actor, episode_id=episode, chunk_index=index, last_chunk=last, demo=demo)


def disk_state(root):
    return (root / MANIFEST).read_bytes(), sorted(p.name for p in (root / "staging").iterdir())


def test_chunks_in_any_order_commit_the_whole_episode_once_the_last_and_all_earlier_are_in(tmp_path):
    replay = open_replay(tmp_path)
    inserts = ChunkedInserts(replay)
    ep = make_episode(12, tag=1)
    c0, c1, c2 = chunks_of(ep)
    assert insert(inserts, c2[1], 2, True).status == "staged"  # last first: index 0 and 1 still missing
    assert insert(inserts, c0[1], 0, False).status == "staged"
    assert len(replay) == 0 and inserts.staged_chunks == 2
    result = insert(inserts, c1[1], 1, False)
    assert result.status == "committed" and result.committed_steps == 12
    assert len(replay) == 1 and replay.num_steps() == 12 and inserts.staged_chunks == 0
    assert not list((tmp_path / "staging").iterdir())
    entry = replay.storage.find(episode_key("a0", 7))
    steps = replay.storage.load_steps(entry)
    np.testing.assert_array_equal(steps["action"], ep.action)
    np.testing.assert_array_equal(steps["reward"], ep.reward)
    np.testing.assert_array_equal(replay.storage.load_frames(entry)[:, 0], ep.images[:, 0])


def test_duplicates_of_staged_and_committed_chunks_write_nothing(tmp_path):
    inserts = ChunkedInserts(open_replay(tmp_path))
    (_, c0, _), (_, c1, _), (_, c2, _) = chunks_of(make_episode(12, tag=2))
    insert(inserts, c0, 0, False)
    before = disk_state(tmp_path)
    assert insert(inserts, c0, 0, False).duplicate
    assert disk_state(tmp_path) == before
    insert(inserts, c1, 1, False)
    insert(inserts, c2, 2, True)
    before = disk_state(tmp_path)
    for index, chunk, last in ((0, c0, False), (2, c2, True)):
        result = insert(inserts, chunk, index, last)
        assert result.duplicate and result.committed_steps == 0, result
    assert disk_state(tmp_path) == before
    assert len(inserts.replay) == 1 and inserts.replay.num_steps() == 12


def test_a_key_with_other_content_is_refused_staged_or_committed(tmp_path):
    inserts = ChunkedInserts(open_replay(tmp_path))
    (_, c0, _), (_, c1, _) = chunks_of(make_episode(9, tag=3), bounds=(0, 4, 9))
    other = piece(make_episode(9, tag=4), 0, 4)
    insert(inserts, c0, 0, False)
    with pytest.raises(ValueError, match="already staged with different content"):
        insert(inserts, other, 0, False)
    insert(inserts, c1, 1, True)
    with pytest.raises(ValueError, match="differs from the stored one"):
        insert(inserts, other, 0, False)
    with pytest.raises(ValueError, match="differs from the stored one"):  # index past the committed episode
        insert(inserts, c1, 5, True)


@pytest.mark.parametrize("change, match", [
    ({"task": "stack_wine"}, "task differ"),
    ({"seed": 99}, "seed differ"),
    ({"description": "other"}, "description differ"),
])
def test_a_chunk_disagreeing_with_its_episode_is_refused(tmp_path, change, match):
    inserts = ChunkedInserts(open_replay(tmp_path))
    ep = make_episode(9, tag=5)
    insert(inserts, piece(ep, 0, 4), 0, False)
    before = disk_state(tmp_path)
    with pytest.raises(ValueError, match=match):
        insert(inserts, piece(ep, 4, 9, **change), 1, True)
    assert disk_state(tmp_path) == before


def test_chunk_indices_must_agree_with_the_last_chunk(tmp_path):
    inserts = ChunkedInserts(open_replay(tmp_path))
    ep = make_episode(9, tag=6)
    insert(inserts, piece(ep, 4, 9), 1, True)
    with pytest.raises(ValueError, match="beyond the episode's last chunk"):
        insert(inserts, piece(ep, 4, 9), 2, False)
    inserts2 = ChunkedInserts(open_replay(tmp_path / "b"))
    insert(inserts2, piece(ep, 4, 9), 3, False)
    with pytest.raises(ValueError, match="marked last but chunk 3"):
        insert(inserts2, piece(ep, 0, 4), 1, True)


def test_unknown_task_and_oversize_chunks_are_refused_before_anything_is_written(tmp_path):
    replay = open_replay(tmp_path, max_message_bytes=20_000)
    inserts = ChunkedInserts(replay, known_tasks=["stack_wine"])
    with pytest.raises(ValueError, match="unknown task 'phone_on_base'"):
        insert(inserts, make_episode(3, tag=0), 0, True)
    inserts = ChunkedInserts(replay, known_tasks=["phone_on_base"])
    with pytest.raises(ValueError, match="more than max_message_bytes 20000"):
        insert(inserts, make_episode(30, tag=0), 0, True)  # 30 x 4 views x 16 x 16 x 3 = 92 kB
    assert len(replay) == 0 and not list((tmp_path / "staging").iterdir())


def test_staged_chunks_survive_a_reopen_and_complete_afterwards(tmp_path):
    ep = make_episode(12, tag=5)
    (_, c0, _), (_, c1, _), (_, c2, _) = chunks_of(ep)
    inserts = ChunkedInserts(open_replay(tmp_path))
    insert(inserts, c0, 0, False)
    insert(inserts, c1, 1, False)
    del inserts
    reopened = ChunkedInserts(open_replay(tmp_path))
    assert reopened.staged_chunks == 2 and len(reopened.replay) == 0
    assert insert(reopened, c1, 1, False).duplicate
    assert insert(reopened, c2, 2, True).status == "committed"
    assert reopened.replay.num_steps() == 12


def test_a_crash_between_the_last_chunk_and_the_manifest_is_committed_on_reopen(tmp_path, monkeypatch):
    ep = make_episode(12, tag=4)
    inserts = ChunkedInserts(open_replay(tmp_path))
    (_, c0, _), (_, c1, _), (_, c2, _) = chunks_of(ep)
    insert(inserts, c0, 0, False)
    insert(inserts, c1, 1, False)

    def crash(*args, **kwargs):
        raise KeyboardInterrupt("killed before the manifest replace")

    monkeypatch.setattr(inserts.replay.storage, "_replace_manifest", crash)
    with pytest.raises(KeyboardInterrupt):
        insert(inserts, c2, 2, True)  # staged durably, never acknowledged
    monkeypatch.undo()
    reopened = ChunkedInserts(open_replay(tmp_path))
    assert reopened.commit_errors == {}
    assert len(reopened.replay) == 1 and reopened.replay.num_steps() == 12 and reopened.staged_chunks == 0
    assert not list((tmp_path / "staging").iterdir())
    assert insert(reopened, c2, 2, True).duplicate  # the actor's retry of the un-acked chunk
    assert len(reopened.replay) == 1


def test_a_torn_staging_file_is_removed_on_reopen(tmp_path):
    inserts = ChunkedInserts(open_replay(tmp_path))
    insert(inserts, piece(make_episode(9, tag=3), 0, 4), 0, False)
    (tmp_path / "staging" / ".abc.npz.tmp123").write_bytes(b"half a chunk")
    reopened = ChunkedInserts(open_replay(tmp_path))
    assert [p.suffix for p in (tmp_path / "staging").iterdir()] == [".npz"] and reopened.staged_chunks == 1


# ---- the samples-per-insert rate limiter (Reverb's SampleToInsertRatio) ----------------------------------------
def test_limiter_insert_error_buffer_narrows_only_the_insert_side():
    lim = SampleToInsertRatio(samples_per_insert=1.0, min_size_to_sample=4, error_buffer=100.0,
                              insert_error_buffer=3.0)
    assert (lim.min_diff, lim.max_diff) == (4.0 - 100.0, 4.0 + 3.0)
    lim.record_insert(4)
    lim.record_insert(3)  # 3 steps ahead of the ratio: the next insert would pass the narrow upper band
    assert "wait for the learner" in lim.check_insert(1, size=7)
    for _ in range(50):   # the learner may still run far ahead below
        assert lim.check_sample(1, size=7) is None
        lim.record_sample(1)
    with pytest.raises(ValueError, match="insert_error_buffer"):
        SampleToInsertRatio(samples_per_insert=2.0, min_size_to_sample=1, error_buffer=10.0, insert_error_buffer=1.0)


def test_limiter_refuses_samples_below_min_size_to_sample():
    lim = SampleToInsertRatio(samples_per_insert=2.0, min_size_to_sample=10, error_buffer=5.0)
    lim.record_insert(9)
    assert "min_size_to_sample 10" in lim.check_sample(1, size=9)
    assert lim.check_insert(1, size=9) is None  # stage 1: inserts always allowed
    lim.record_insert(1)
    assert lim.check_sample(1, size=10) is None


def test_limiter_keeps_the_ratio_within_the_error_buffer():
    spi, min_size, buffer = 2.0, 10, 5.0
    lim = SampleToInsertRatio(spi, min_size, buffer)
    lim.record_insert(10)
    drawn = 0
    while lim.check_sample(1, size=10) is None:
        lim.record_sample(1)
        drawn += 1
    assert drawn == 5  # error (inserts - min_size) * spi - samples may fall to -error_buffer, no further
    assert "wait for inserts" in lim.check_sample(1, size=10)
    lim.record_insert(3)  # 3 inserts x 2 samples each
    for _ in range(6):
        assert lim.check_sample(1, size=13) is None
        lim.record_sample(1)
    assert lim.check_sample(1, size=13) is not None


def test_limiter_refuses_inserts_beyond_the_error_buffer_when_samples_lag():
    lim = SampleToInsertRatio(samples_per_insert=1.0, min_size_to_sample=4, error_buffer=3.0)
    lim.record_insert(4)
    lim.record_insert(3)  # error now +3: the next insert would exceed the buffer
    assert "wait for the learner" in lim.check_insert(1, size=7)
    lim.record_sample(1)
    assert lim.check_insert(1, size=7) is None


def test_limiter_rejects_a_buffer_that_could_deadlock_and_resumes_at_the_centre():
    with pytest.raises(ValueError, match="error_buffer"):
        SampleToInsertRatio(samples_per_insert=4.0, min_size_to_sample=1, error_buffer=3.0)
    lim = SampleToInsertRatio.resumed(2.0, 10, 5.0, stored=30)
    assert lim.diff == pytest.approx(2.0 * 10)  # the offset: zero error
    assert lim.check_sample(5, size=30) is None and lim.check_sample(6, size=30) is not None
