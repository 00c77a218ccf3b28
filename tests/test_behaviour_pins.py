"""Behaviour pins: expert actions and task states, gate verdicts on the attack suite, the compiler's programs and
the first KMV-MAE losses match tests/golden/behaviour_pins.json within the measured tolerances of
``make_behaviour_pins.TOLERANCES`` (values, not hashes: float bits differ between CPU models of one machine kind;
``tests/golden/pin_spread.py`` shows by how much).

A refactor must keep this green. For an intended behaviour change, regenerate with
``python tests/golden/make_behaviour_pins.py --write`` and say which pins changed, and why, in the commit.
What each section pins is listed in that script's docstring.
"""

from __future__ import annotations

import json

import pytest

from tests.golden import make_behaviour_pins as pins

GOLDEN = json.loads(pins.GOLDEN_PATH.read_text())


def _assert_same(section: str, actual) -> None:
    diff = pins.differences(GOLDEN[section], actual, section, pins.TOLERANCES[section])
    assert not diff, ("behaviour changed (regenerate the pins only if that is intended):\n"
                      + "\n".join(diff[:40]))


@pytest.fixture(scope="module")
def expert_traces():
    return pins.expert_traces()


def test_scripted_expert_actions_and_task_states_are_unchanged(expert_traces):
    _assert_same("expert", pins.expert_pins(expert_traces))
    # Every registered task and seed is pinned, and every pinned expert succeeds.
    assert all(GOLDEN["expert"][k]["success"] for k in GOLDEN["expert"])


def test_recorded_expert_episode_is_unchanged():
    _assert_same("expert_episode", pins.expert_episode_pins())


def test_gate_verdicts_on_the_attack_suite_are_unchanged():
    # An attack added to (or dropped from) that suite shows as "new, not pinned" (or "missing now").
    _assert_same("gate_attacks", pins.gate_attack_pins())


def test_offline_compiler_programs_and_their_gate_verdicts_are_unchanged(expert_traces):
    _assert_same("compiled", pins.compiled_program_pins(expert_traces))


def test_first_kmv_mae_losses_are_unchanged_and_deterministic(tmp_path):
    first = pins.kmv_mae_pins(tmp_path / "a")
    assert pins.kmv_mae_pins(tmp_path / "b") == first, "KMV-MAE pretraining is not deterministic on one thread"
    _assert_same("kmv_mae", first)
