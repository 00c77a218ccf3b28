"""The harness's Fast DDS shm clean-up must never remove a file a live process uses (mapped or held open)."""

from __future__ import annotations

import mmap
import os

from tests.ros_harness import _shm_files, remove_stale_shm


def test_clean_up_keeps_open_lock_files_and_mapped_segments_and_removes_the_rest():
    before = _shm_files()
    names = [f"fastrtps_harnesstest{os.getpid()}_{k}" for k in ("el_open", "mapped", "stale")]
    paths = [f"/dev/shm/{n}" for n in names]
    for p in paths:
        with open(p, "wb") as f:
            f.write(b"\0" * 4096)
    held = open(paths[0], "rb")                  # as Fast DDS holds its *_el port locks: open, flock, not mapped
    with open(paths[1], "r+b") as f:
        mapped = mmap.mmap(f.fileno(), 4096)     # as a participant maps its segment
    try:
        removed = remove_stale_shm(before)
        assert names[2] in removed and names[0] not in removed and names[1] not in removed
        assert os.path.exists(paths[0]) and os.path.exists(paths[1]) and not os.path.exists(paths[2])
    finally:
        held.close()
        mapped.close()
    assert sorted(remove_stale_shm(before)) == sorted(names[:2])
