"""launch_scripts/run.sh as a user starts it: a RESOLUTION that disagrees with the demos already in OUT stops the
job before any training, naming both sizes, instead of pretraining an encoder the demos cannot feed."""

from __future__ import annotations

import json
import os
import subprocess

import pytest

from tests.ros_harness import ROOT

pytestmark = pytest.mark.e2e


def test_run_sh_refuses_demos_at_another_resolution(tmp_path):
    meta = tmp_path / "out" / "demos" / "meta"
    meta.mkdir(parents=True)
    (meta / "info.json").write_text(json.dumps({"num_episodes": 50, "resolution": 64}))
    env = {**os.environ, "RESOLUTION": "96", "OUT": str(tmp_path / "out"), "TASK": "phone_on_base"}
    proc = subprocess.run(["bash", str(ROOT / "launch_scripts" / "run.sh")], env=env, cwd=ROOT,
                          capture_output=True, text=True, timeout=600)
    assert proc.returncode == 2, proc.stdout[-2000:] + proc.stderr[-2000:]
    assert "holds 64 px demos but RESOLUTION=96" in proc.stderr
    assert not (tmp_path / "out" / "kmv_mae").exists()     # stopped before pretraining
    assert "== sense" not in proc.stdout
