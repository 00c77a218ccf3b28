"""The tests' deadline wait: it returns once the condition holds, fails fast when the process died, and names
what it waited for when the deadline passes."""

import time

import pytest

from tests.waiting import wait_until


def test_returns_once_the_condition_holds():
    polls = []
    wait_until(lambda: polls.append(1) or len(polls) >= 3, 30, "three polls", interval_s=0.01)
    assert len(polls) == 3


def test_times_out_naming_what_it_waited_for_with_the_details():
    with pytest.raises(TimeoutError, match=r"the sky falling: not within 0.05 s\nlog tail"):
        wait_until(lambda: False, 0.05, "the sky falling", interval_s=0.01, details=lambda: "log tail")


def test_a_dead_process_ends_the_wait_before_the_deadline():
    start = time.monotonic()
    with pytest.raises(AssertionError, match="node ready: replay_node died"):
        wait_until(lambda: False, 600, "node ready", interval_s=0.01, died=lambda: "replay_node died")
    assert time.monotonic() - start < 60


def test_between_replaces_the_sleep():
    spun = []
    wait_until(lambda: len(spun) >= 2, 30, "two spins", between=spun.append, interval_s=0.25)
    assert spun == [0.25, 0.25]
