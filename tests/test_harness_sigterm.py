"""SIGTERM to a running test session still tears its fixtures down (tests/stop_signal.py, installed by conftest).

A child pytest loads the suite's own conftest as a plugin, runs one test that holds a fixture and waits, and gets
SIGTERM while it waits; the fixture's teardown must have run by the time the child exits. With the default SIGTERM
disposition the child dies at once and the teardown marker never appears.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time

from tests.ros_harness import ROOT

CHILD_TEST = '''
import os, pathlib, time
import pytest

MARK = pathlib.Path(os.environ["SIGTERM_TEST_DIR"])


@pytest.fixture
def resource():
    try:
        yield
    finally:
        (MARK / "torn_down").write_text("yes")


def test_waits_for_the_signal(resource):
    (MARK / "started").write_text("yes")
    deadline = time.monotonic() + 300
    while time.monotonic() < deadline:
        time.sleep(0.05)
'''


def _wait_for(path, proc, deadline_s):
    deadline = time.monotonic() + deadline_s
    while time.monotonic() < deadline:
        if path.exists() or proc.poll() is not None:
            return path.exists()
        time.sleep(0.05)
    return path.exists()


def test_sigterm_to_pytest_runs_fixture_teardown(tmp_path):
    work = tmp_path / "child"
    work.mkdir()
    (work / "test_child.py").write_text(CHILD_TEST)
    env = dict(os.environ, SIGTERM_TEST_DIR=str(work), PYTHONPATH=str(ROOT))
    proc = subprocess.Popen([sys.executable, "-m", "pytest", "-q", "-p", "tests.conftest", "-p", "no:cacheprovider",
                             "--rootdir", str(work), str(work / "test_child.py")],
                            cwd=ROOT, env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                            start_new_session=True)
    try:
        assert _wait_for(work / "started", proc, 120), "the child test never started:\n" + (
            proc.communicate(timeout=30)[0] if proc.poll() is not None else "")
        os.kill(proc.pid, signal.SIGTERM)
        out, _ = proc.communicate(timeout=120)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait(timeout=30)
    assert (work / "torn_down").exists(), "SIGTERM skipped the fixture's teardown:\n" + out
    assert proc.returncode != 0, out              # interrupted, not passed
