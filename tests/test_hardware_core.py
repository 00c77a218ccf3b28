"""The Franka driver's ROS-free core: frames, workspace, trajectory limits, rate keeping, camera composition,
and FrankaArm against the fake pylibfranka Robot / Gripper (tests/fake_franka.py)."""

from __future__ import annotations

import numpy as np
import pytest

from robohorizon_nodes.config import ConfigError, load_section
from robohorizon_nodes.hardware.cameras import CameraComposer, CameraFrameError, frame_to_rgb, square_resize
from robohorizon_nodes.hardware.config import MOTION_TICK_S
from robohorizon_nodes.hardware.franka_arm import JOINT_NAMES, ArmFault, FrankaArm, probe_fci
from robohorizon_nodes.hardware.frames import (BaseFrame, displaced_pose, pose_from_column_major,
                                               pose_to_column_major, rot_z)
from robohorizon_nodes.hardware.motion import (CartesianLimits, StepDeadline, Workspace, cartesian_step,
                                               joint_move, trapezoid_fraction)
from tests.fake_franka import HOME_POSE, HOME_Q, FakeFranka


# ---- frames -----------------------------------------------------------------------------------------------------
def test_column_major_round_trip_matches_libfranka_layout():
    pose = np.eye(4)
    pose[:3, :3] = rot_z(0.4)
    pose[:3, 3] = (0.1, 0.2, 0.3)
    flat = pose_to_column_major(pose)
    assert flat[12:15] == [0.1, 0.2, 0.3]                 # libfranka: translation at 12, 13, 14
    np.testing.assert_allclose(pose_from_column_major(flat), pose)
    with pytest.raises(ValueError, match="16 finite"):
        pose_from_column_major([np.nan] * 16)
    with pytest.raises(ValueError, match="rigid"):
        pose_from_column_major([2.0] * 16)


def test_world_deltas_rotate_into_a_yawed_base_frame():
    frame = BaseFrame((-0.55, 0.0, 0.625), yaw_rad=np.pi / 2)
    np.testing.assert_allclose(frame.world_to_base_vector([1.0, 0.0, 0.0]), [0.0, -1.0, 0.0], atol=1e-12)
    p = np.array([0.3, -0.2, 0.1])
    np.testing.assert_allclose(frame.world_to_base_point(frame.base_to_world_point(p)), p, atol=1e-12)
    moved = displaced_pose(HOME_POSE, [0.01, 0.0, 0.0], 0.1, frame)
    np.testing.assert_allclose(moved[:3, 3] - HOME_POSE[:3, 3], [0.0, -0.01, 0.0], atol=1e-12)
    np.testing.assert_allclose(moved[:3, :3], rot_z(0.1) @ HOME_POSE[:3, :3])


# ---- bounds, limits, rate ----------------------------------------------------------------------------------------
def test_workspace_names_each_axis_outside_and_rejects_nan():
    ws = Workspace((0.25, -0.35, 0.03), (0.80, 0.35, 0.50))
    assert ws.violation([0.5, 0.0, 0.2]) is None
    reason = ws.violation([0.9, 0.0, 0.01])
    assert "x=0.900 m not in [0.250, 0.800]" in reason and "z=0.010" in reason and "y=" not in reason
    assert "non-finite" in ws.violation([np.nan, 0, 0])


LIMITS = CartesianLimits(max_speed_m_s=0.25, max_acceleration_m_s2=2.0, max_yaw_rate_rad_s=1.0,
                         max_yaw_acceleration_rad_s2=8.0, min_duration_s=0.1)


def _speeds_and_accelerations(positions: np.ndarray, start: np.ndarray):
    p = np.vstack([start, start, positions, positions[-1]])    # at rest before and after
    v = np.diff(p, axis=0) / MOTION_TICK_S
    a = np.diff(v, axis=0) / MOTION_TICK_S
    return np.linalg.norm(v, axis=1), np.linalg.norm(a, axis=1)


@pytest.mark.parametrize("delta", [(0.02, 0.0, 0.0), (0.02, -0.02, 0.02), (0.001, 0.0, 0.0), (0.0, 0.0, 0.0)])
def test_a_step_trajectory_stays_within_speed_and_acceleration_and_ends_exactly_on_target(delta):
    target = HOME_POSE.copy()
    target[:3, 3] += delta
    poses = cartesian_step(HOME_POSE, target, 0.0, LIMITS)
    speed, acc = _speeds_and_accelerations(poses[:, :3, 3], HOME_POSE[:3, 3])
    assert speed.max() <= LIMITS.max_speed_m_s * 1.001 and acc.max() <= LIMITS.max_acceleration_m_s2 * 1.01
    np.testing.assert_array_equal(poses[-1], target)
    assert len(poses) >= 100                                     # never shorter than the 0.1 s control period


def test_a_long_move_takes_longer_than_the_period_instead_of_breaking_the_limits():
    target = HOME_POSE.copy()
    target[0, 3] += 0.2
    poses = cartesian_step(HOME_POSE, target, 0.0, LIMITS)
    assert len(poses) == pytest.approx(1200, abs=1)             # 1.5 * 0.2 m / 0.25 m/s = 1.2 s
    speed, _ = _speeds_and_accelerations(poses[:, :3, 3], HOME_POSE[:3, 3])
    assert speed.max() <= 0.25 * 1.001


def test_yaw_is_rate_limited_and_reached():
    target = HOME_POSE.copy()
    target[:3, :3] = rot_z(0.5) @ HOME_POSE[:3, :3]
    poses = cartesian_step(HOME_POSE, target, 0.5, LIMITS)
    yaw = np.unwrap([np.arctan2(p[1, 0], p[0, 0]) for p in poses])
    rate = np.abs(np.diff(np.concatenate([[yaw[0]], yaw]))) / MOTION_TICK_S
    assert rate.max() <= 1.0 * 1.01 and yaw[-1] - np.arctan2(HOME_POSE[1, 0], HOME_POSE[0, 0]) == pytest.approx(0.5)


def test_trapezoid_is_continuous_and_monotone():
    s = trapezoid_fraction(np.linspace(0, 1, 3001), 1.0)
    assert s[0] == 0 and s[-1] == pytest.approx(1.0) and np.all(np.diff(s) >= 0)
    assert np.abs(np.diff(s)).max() < 1.6 / 3000 * 1.01


def test_joint_move_limits_the_furthest_joint():
    path = joint_move(np.zeros(7), [0.5, 0, 0, 0, 0, 0, 0.1], 0.5, 1.0)
    v = np.abs(np.diff(np.vstack([np.zeros(7), path]), axis=0)) / MOTION_TICK_S
    assert v.max() <= 0.5 * 1.001 and path[-1][0] == 0.5


def test_step_deadline_rejects_a_late_action():
    d = StepDeadline(timeout_s=1.0)
    assert d.missed(5.0) is None                                  # nothing published yet
    d.start(10.0)
    assert d.missed(10.9) is None
    assert "late action: arrived 1.50 s" in d.missed(11.5)


def test_config_rejects_unsafe_values_naming_the_field():
    with pytest.raises(ConfigError, match="workspace_low_m"):
        load_section("franka", overrides={"workspace_low_m": (0.9, -0.35, 0.03)})
    with pytest.raises(ConfigError, match="jerk"):
        load_section("franka", overrides={"max_acceleration_m_s2": 10.0})
    with pytest.raises(ConfigError, match=r"home_joint_pos_rad\[3\]"):
        load_section("franka", overrides={"home_joint_pos_rad": (0.0, 0.0, 0.0, 0.5, 0.0, 1.0, 0.0)})
    with pytest.raises(ConfigError, match="camera_topics"):
        load_section("franka", overrides={"camera_topics": ("a", "b")})


# ---- cameras -----------------------------------------------------------------------------------------------------
def test_frames_of_every_supported_encoding_become_rgb():
    rgb = np.arange(2 * 3 * 3, dtype=np.uint8).reshape(2, 3, 3)
    np.testing.assert_array_equal(frame_to_rgb(rgb.tobytes(), 2, 3, "rgb8", 9), rgb)
    np.testing.assert_array_equal(frame_to_rgb(rgb[:, :, ::-1].tobytes(), 2, 3, "bgr8", 9), rgb)
    rgba = np.concatenate([rgb, np.full((2, 3, 1), 255, np.uint8)], axis=2)
    padded = np.concatenate([rgba.reshape(2, 12), np.zeros((2, 4), np.uint8)], axis=1)   # row padding
    np.testing.assert_array_equal(frame_to_rgb(padded.tobytes(), 2, 3, "rgba8", 16), rgb)
    with pytest.raises(CameraFrameError, match="wrist: encoding '16UC1' not supported"):
        frame_to_rgb(b"\0" * 12, 2, 3, "16UC1", 6, view="wrist")
    with pytest.raises(CameraFrameError, match="bytes"):
        frame_to_rgb(b"\0" * 5, 2, 3, "rgb8", 9)


def test_square_resize_crops_the_centre_and_averages_areas():
    image = np.zeros((480, 640, 3), np.uint8)
    image[:, 80:560] = 200                       # the centre square is uniform; the side bands are cropped away
    out = square_resize(image, 64)
    assert out.shape == (64, 64, 3) and np.all(out == 200)
    checker = (np.indices((128, 128)).sum(0) % 2 * 255).astype(np.uint8)[:, :, None].repeat(3, 2)
    assert np.all(np.abs(square_resize(checker, 64).astype(int) - 128) <= 1)   # area average, not a sample


def _composer():
    topics = {v: f"cam/{v}" for v in ("front", "left_shoulder", "right_shoulder", "wrist")}
    return CameraComposer(topics, resolution=16, tolerance_s=0.1)


def test_composer_rejects_a_missing_view_and_a_stale_one_with_the_reason():
    c = _composer()
    now = 10_000_000_000
    for view in ("front", "left_shoulder", "right_shoulder"):
        c.add(view, np.zeros((32, 48, 3), np.uint8), now)
    with pytest.raises(CameraFrameError, match=r"no frame yet from camera wrist \(topic cam/wrist\)"):
        c.compose(now)
    c.add("wrist", np.zeros((32, 48, 3), np.uint8), now - 250_000_000)
    with pytest.raises(CameraFrameError, match="stale frame from camera wrist.*0.250 s old, tolerance 0.100"):
        c.compose(now)
    c.add("wrist", np.zeros((32, 48, 3), np.uint8), now + 500_000_000)
    with pytest.raises(CameraFrameError, match="in the future"):
        c.compose(now)
    c.add("wrist", np.full((32, 48, 3), 7, np.uint8), now - 50_000_000)
    images = c.compose(now)
    assert {k: v.shape for k, v in images.items()} == {v: (16, 16, 3) for v in images} and images["wrist"][0, 0, 0] == 7


# ---- FrankaArm against the fake ----------------------------------------------------------------------------------
def _arm(fake: FakeFranka, **overrides) -> FrankaArm:
    cfg = load_section("franka", overrides={"robot_ip": "fake-robot", **overrides})
    return FrankaArm(cfg, fake.robot_factory, fake.gripper_factory)


def _homed_arm(**overrides) -> tuple[FakeFranka, FrankaArm]:
    fake = FakeFranka()
    arm = _arm(fake, **overrides)
    arm.connect()
    arm.go_home()
    return fake, arm


def test_go_home_moves_in_joint_space_and_opens_the_gripper():
    fake = FakeFranka()
    arm = _arm(fake)
    arm.connect()
    summary = arm.go_home()
    assert np.allclose(fake.q, HOME_Q) and fake.width == 0.08 and "home in" in summary
    assert [c[0] for c in fake.commands][-1] == "gripper_move"
    np.testing.assert_allclose(arm.target, HOME_POSE)
    assert len(JOINT_NAMES) == 9 and arm.read().joint_pos.shape == (9,)


def test_a_step_streams_a_limited_motion_to_the_world_frame_target_and_closes_the_gripper():
    fake, arm = _homed_arm()
    n = len(fake.commands)
    arm.step([0.02, 0.0, -0.01], 0.0, gripper_open=False)
    moves = fake.commands[n:]
    cart = [c for c in moves if c[0] == "cartesian"]
    assert len(cart) >= 100 and cart[-1][2] and not any(c[2] for c in cart[:-1])   # finished once, at the end
    np.testing.assert_allclose(fake.pose[:3, 3], HOME_POSE[:3, 3] + (0.02, 0.0, -0.01), atol=1e-12)
    assert moves[-1][0] == "gripper_grasp" and not arm.read().gripper_open


def test_a_reflex_stops_the_motion_and_only_configured_recovery_clears_it():
    fake, arm = _homed_arm()
    fake.inject_reflex(after_ticks=20)
    with pytest.raises(ArmFault, match="reflex") as info:
        arm.step([0.02, 0.0, 0.0], 0.0, True)
    assert info.value.kind == "reflex" and "stop" in fake.calls
    with pytest.raises(ArmFault, match="reflex"):       # a faulted arm refuses further steps
        arm.step([0.0, 0.0, 0.0], 0.0, True)
    with pytest.raises(ArmFault, match="automatic_error_recovery:=true"):
        arm.go_home()
    assert "automatic_error_recovery" not in fake.calls
    recovering = _arm(fake, automatic_error_recovery=True)
    recovering.robot, recovering.gripper, recovering.fault = arm.robot, arm.gripper, arm.fault
    assert "recovered from reflex" in recovering.go_home() and "automatic_error_recovery" in fake.calls
    recovering.step([0.01, 0.0, 0.0], 0.0, True)


def test_a_lost_connection_stops_and_the_next_home_reconnects_and_recovers_only_if_configured():
    fake, arm = _homed_arm()
    fake.inject_disconnect(after_ticks=5)
    with pytest.raises(ArmFault, match="network"):
        arm.step([0.01, 0.0, 0.0], 0.0, True)
    assert arm.robot is None
    with pytest.raises(ArmFault, match="reflex"):       # reconnected, but the arm stopped in a reflex
        arm.go_home()
    assert fake.in_reflex and "automatic_error_recovery" not in fake.calls

    fake, arm = _homed_arm(automatic_error_recovery=True)
    fake.inject_disconnect(after_ticks=5)
    with pytest.raises(ArmFault, match="network"):
        arm.step([0.01, 0.0, 0.0], 0.0, True)
    fake.refuse_connections = True
    with pytest.raises(ArmFault, match="network"):
        arm.go_home()
    fake.refuse_connections = False
    assert "reconnected, recovered" in arm.go_home() and fake.connection == 2   # the refused try made none


def test_the_fake_turns_a_motion_beyond_frankas_limits_into_a_reflex():
    """The fake is strict enough to catch an unlimited trajectory (so the limiter tests mean something)."""
    fake, arm = _homed_arm()
    arm.limits = CartesianLimits(100.0, 1000.0, 100.0, 1000.0, 0.001)   # what the config would never allow
    with pytest.raises(ArmFault, match="limits_violation"):
        arm.step([0.0, 0.0, 0.02], 0.0, True)


def test_probe_refuses_an_address_that_does_not_answer():
    assert "does not answer on the FCI port 1000" in probe_fci("127.0.0.1", 0.5)
