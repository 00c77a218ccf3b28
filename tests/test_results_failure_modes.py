"""results/failure_modes.py: each failed episode's mode and the next stage's distances, from its task state."""

import numpy as np
import pytest

from robohorizon_nodes.data.episode import EpisodeBuilder
from robohorizon_nodes.results.failure_modes import episode_mode, summarize_modes
from robohorizon_nodes.sim.tasks import TASKS

STAGES = TASKS["phone_on_base"].spec.stages   # grasp_phone (gripper-phone), place_on_base (phone-base)
NAMES = ("gripper.x", "gripper.y", "gripper.z", "phone.x", "phone.y", "phone.z", "base.x", "base.y", "base.z",
         "grasped.phone", "on.phone.base")


def episode(rows, seed=0):
    """rows: per step (gripper xyz, phone xyz, base xyz, grasped, on, stage, gripper_open, action xyz)."""
    b = EpisodeBuilder("phone_on_base", seed, NAMES)
    for g, p, base, grasped, on, stage, g_open, act in rows:
        b.add(images=np.zeros((4, 8, 8, 3), np.uint8), joint_pos=np.zeros(9), joint_vel=np.zeros(9),
              gripper_open=g_open, gripper_opening_m=0.04, state=[*g, *p, *base, grasped, on],
              action=[*act, 1.0], stage=stage, success=bool(on))
    return b.build()


BASE = (0.3, 0.0, 0.625)


def test_holding_at_the_limit_over_the_base_reports_the_phone_base_distances():
    rows = [((0.0, 0.2, 0.7), (0.0, 0.2, 0.63), BASE, 0, 0, 0, 1.0, (0.5, 0, 0)),
            ((0.0, 0.2, 0.64), (0.0, 0.2, 0.63), BASE, 1, 0, 1, 0.0, (0.0, 0, 0)),    # grasped: stage 1
            ((0.2, 0.0, 0.70), (0.2, 0.0, 0.69), BASE, 1, 0, 1, 0.0, (0.0, 0, 0)),    # 10 cm short in x, 6.5 up
            ((0.28, 0.0, 0.70), (0.28, 0.0, 0.69), BASE, 1, 0, 1, 0.0, (0.0, 0, 0))]
    m = episode_mode(episode(rows), STAGES, tail=2)
    assert m["mode"] == "holding_at_end" and m["furthest_stage"] == 1 and not m["success"]
    assert m["reach_pair"] == ["phone", "base"]
    assert m["reach_end_m"] == pytest.approx(np.hypot(0.02, 0.065), abs=1e-5)
    assert m["reach_min_m"] == pytest.approx(np.hypot(0.02, 0.065), abs=1e-5)
    assert m["grasps_gained"] == 1 and m["grasps_lost"] == 0 and m["gripper_toggles"] == 1
    assert m["motion_end"] == pytest.approx(0.0)   # the last two actions (the final row has none) are still


def test_a_grasp_lost_after_the_first_stage_and_a_never_grasped_episode():
    lost = [((0.0, 0.2, 0.64), (0.0, 0.2, 0.63), BASE, 1, 0, 1, 0.0, (0.3, 0, 0)),
            ((0.1, 0.1, 0.7), (0.1, 0.1, 0.63), BASE, 0, 0, 1, 1.0, (0.3, 0, 0))]     # dropped beside the base
    m = episode_mode(episode(lost), STAGES)
    assert m["mode"] == "lost_grasp" and m["grasps_lost"] == 1
    assert m["motion_end"] == pytest.approx(0.3) and m["net_motion_end"] == pytest.approx(0.3)
    never = [((0.0, 0.0, 0.8), (0.0, 0.2, 0.63), BASE, 0, 0, 0, 1.0, (0.1, 0, 0)),
             ((0.0, 0.1, 0.7), (0.0, 0.2, 0.63), BASE, 0, 0, 0, 0.0, (0.1, 0, 0))]
    m = episode_mode(episode(never, seed=5), STAGES)
    assert m["mode"] == "never_grasped" and m["reach_pair"] == ["gripper", "phone"]
    assert m["reach_end_m"] == pytest.approx(np.hypot(0.1, 0.07), abs=1e-5)
    assert m["reach_min_m"] == pytest.approx(np.hypot(0.1, 0.07), abs=1e-5)


def test_success_has_no_next_stage_and_the_summary_groups_by_stage_then_mode():
    done = [((0.0, 0.2, 0.64), (0.0, 0.2, 0.63), BASE, 1, 0, 1, 0.0, (0.3, 0, 0)),
            ((0.3, 0.0, 0.66), (0.3, 0.0, 0.643), BASE, 0, 1, 2, 1.0, (0.0, 0, 0))]
    ok = episode_mode(episode(done, seed=1), STAGES)
    assert ok["mode"] == "success" and ok["reach_end_m"] is None
    never = [((0.0, 0.0, 0.8), (0.0, 0.2, 0.63), BASE, 0, 0, 0, 1.0, (0.1, 0, 0))] * 2
    rows = summarize_modes([ok, episode_mode(episode(never, seed=2), STAGES), episode_mode(episode(never, seed=3),
                                                                                          STAGES)])
    assert [(r["furthest_stage"], r["mode"], r["count"]) for r in rows] == [(0, "never_grasped", 2), (2, "success", 1)]
    assert rows[0]["seeds"] == [2, 3] and rows[0]["share"] == pytest.approx(2 / 3)


def test_tail_must_be_positive():
    with pytest.raises(ValueError, match="tail"):
        episode_mode(episode([((0, 0, 0), (0, 0, 0), BASE, 0, 0, 0, 1.0, (0, 0, 0))] * 2), STAGES, tail=0)


def test_back_and_forth_motion_has_a_small_net_motion():
    rows = [((0.0, 0.0, 0.8), (0.0, 0.2, 0.63), BASE, 0, 0, 0, 1.0, (0.01 * (-1) ** t, 0, 0)) for t in range(5)]
    m = episode_mode(episode(rows), STAGES, tail=4)    # +1, -1, +1, -1 cm: 1 cm a step, no net motion
    assert m["motion_end"] == pytest.approx(0.01) and m["net_motion_end"] == pytest.approx(0.0, abs=1e-9)


def test_an_episode_without_stage_labels_gets_no_distances_rather_than_the_last_stages():
    rows = [((0.0, 0.0, 0.8), (0.0, 0.2, 0.63), BASE, 0, 0, -1, 1.0, (0.1, 0, 0))] * 3   # stage -1: unknown
    m = episode_mode(episode(rows), STAGES)
    assert m["furthest_stage"] == -1 and m["reach_pair"] is None and m["reach_end_m"] is None
