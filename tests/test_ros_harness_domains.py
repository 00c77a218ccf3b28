"""Test runs side by side on one host get disjoint ROS domains (tests/ros_harness.py: slot_domains)."""

from __future__ import annotations

import subprocess
import sys

from tests.ros_harness import ROOT, TEST_DOMAINS, slot_domains, unique_domain_id


def test_a_second_test_process_gets_domains_disjoint_from_this_ones():
    mine = set(slot_domains())
    assert mine <= set(TEST_DOMAINS) and len(mine) >= 2
    assert {unique_domain_id() for _ in range(3 * len(mine))} <= mine - {slot_domains()[0]}
    probe = ("from tests.ros_harness import slot_domains, unique_domain_id; "
             "print(list(slot_domains()), unique_domain_id())")
    out = subprocess.run([sys.executable, "-c", probe], cwd=ROOT, capture_output=True, text=True, timeout=120,
                         check=True).stdout.split("]")
    theirs = {int(x) for x in out[0].strip(" [").split(",")}
    assert theirs and not theirs & mine, (sorted(mine), sorted(theirs))
    assert int(out[1]) in theirs
