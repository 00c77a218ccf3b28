"""The PyBullet scene: determinism, cameras at 64/96/128 px, action limits, proprioception, assets."""

from __future__ import annotations

import numpy as np
import pytest

from robohorizon_nodes.config import load_section
from robohorizon_nodes.data.episode import VIEW_NAMES
from robohorizon_nodes.sim.scene import Scene, clip_action


def _random_actions(n: int, seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    actions = rng.uniform(-0.03, 0.03, size=(n, 4))  # beyond max_delta_m on purpose: clipping is part of it
    actions[:, 3] = (rng.random(n) < 0.5).astype(float)
    return actions


def _run(scene: Scene, task: str, seed: int, actions: np.ndarray):
    obs = [scene.reset(task, seed)]
    for a in actions:
        obs.append(scene.step(a))
    return obs


def test_same_seed_and_actions_give_bit_identical_observations(tmp_path):
    cfg = load_section("sim", preset="cpu", overrides={"cache_dir": str(tmp_path)})
    actions = _random_actions(25, seed=1)
    with Scene(cfg) as a, Scene(cfg) as b:
        _run(b, "put_rubbish_in_bin", 3, actions[:5])  # b has history; reset must erase it
        run_a = _run(a, "stack_wine", 7, actions)
        run_b = _run(b, "stack_wine", 7, actions)
    for oa, ob in zip(run_a, run_b):
        for view in VIEW_NAMES:
            assert np.array_equal(oa.images[view], ob.images[view])
        assert np.array_equal(oa.joint_pos, ob.joint_pos) and np.array_equal(oa.joint_vel, ob.joint_vel)
        assert oa.task_state == ob.task_state
    # and the actions really did something
    assert not np.array_equal(run_a[0].images["wrist"], run_a[-1].images["wrist"])


def test_different_seeds_give_different_scenes():
    with Scene() as scene:
        s0 = scene.reset("phone_on_base", 0, render=False).task_state
        s1 = scene.reset("phone_on_base", 1, render=False).task_state
    assert (s0["phone.x"], s0["phone.y"]) != (s1["phone.x"], s1["phone.y"])


@pytest.mark.parametrize("resolution", [64, 96, 128])
def test_four_square_rgb_views_with_intrinsics(resolution):
    cfg = load_section("sim", preset="cpu", overrides={"resolution": resolution})
    with Scene(cfg) as scene:
        obs = scene.reset("phone_on_base", 0)
    assert tuple(obs.images) == VIEW_NAMES
    stack = obs.image_stack()
    assert stack.shape == (4, resolution, resolution, 3) and stack.dtype == np.uint8
    for view in VIEW_NAMES:
        k = obs.camera_k[view]
        assert k.shape == (3, 3)
        assert k[0, 2] == k[1, 2] == resolution / 2 and k[0, 0] == k[1, 1] > 0 and k[2, 2] == 1
        assert obs.images[view].std() > 5, f"{view} view looks blank"
    # four different viewpoints
    for i in range(4):
        for j in range(i + 1, 4):
            assert not np.array_equal(stack[i], stack[j])


def test_body_ids_label_the_pixels_the_rgb_view_shows():
    """The segmentation benchmarks/object_pixels.py counts is the RGB view's: same view, same projection."""
    with Scene(load_section("sim", preset="cpu")) as scene:
        obs = scene.reset("phone_on_base", 0)
        hand = scene.robot.hand_pose()
        phone, table = scene.task.bodies["phone"], scene.table
        ids = scene.cameras.body_ids("front", *hand)
        ids_128 = scene.cameras.body_ids("front", *hand, resolution=128)
    rgb = obs.images["front"].astype(float)
    assert ids.shape == rgb.shape[:2] and ids_128.shape == (128, 128)
    on_phone, on_table = ids == phone, ids == table
    assert on_phone.sum() >= 10 and on_table.sum() > 500
    # the phone's pixels look like the phone, not the table around it
    assert np.abs(rgb[on_phone].mean(0) - rgb[on_table].mean(0)).max() > 40
    assert 3.0 < (ids_128 == phone).sum() / on_phone.sum() < 5.0     # four times the pixels at twice the side


def test_focal_length_matches_field_of_view():
    cfg = load_section("sim", preset="cpu", overrides={"resolution": 96})
    with Scene(cfg) as scene:
        k = scene.camera_k["front"]
    assert k[0, 0] == pytest.approx(48 / np.tan(np.deg2rad(cfg.front_camera.fov_deg) / 2))


def test_wrist_view_moves_with_the_hand_and_fixed_views_do_not_see_a_moving_camera():
    with Scene() as scene:
        first = scene.reset("phone_on_base", 0)
        for _ in range(8):
            last = scene.step([0.02, 0.0, 0.0, 1.0])
        # Pixels alone cannot tell (the wrist view too is ~93% unchanged after this move, the fixed ones 93-96%),
        # so also render one physical state for two hand poses: only the wrist camera follows the hand.
        pos, rot = scene.robot.hand_pose()
        here, moved = scene.cameras.render(pos, rot), scene.cameras.render(pos + np.array([0.0, 0.05, 0.05]), rot)
    assert np.abs(first.images["wrist"].astype(int) - last.images["wrist"].astype(int)).mean() > 3
    # the arm moved, but the fixed camera did not: most of the front view (the table) is unchanged
    same = np.all(first.images["front"] == last.images["front"], axis=-1).mean()
    assert same > 0.6
    for view in VIEW_NAMES:
        assert np.array_equal(here[view], moved[view]) == (view != "wrist"), view


def test_end_effector_step_is_clipped_to_max_delta():
    with Scene() as scene:
        scene.reset("phone_on_base", 0, render=False)
        limit = scene.cfg.max_delta_m
        before = scene.robot.target_m.copy()
        scene.step([0.5, -0.5, 0.005, 1.0], render=False)
        moved = scene.robot.target_m - before
        assert moved == pytest.approx([limit, -limit, 0.005], abs=1e-9)
        for _ in range(10):  # the measured grasp point follows, never faster than the limit allows
            scene.step([0.0, 0.0, 0.0, 1.0], render=False)
        measured = scene.robot.grasp_position_m() - before
        assert np.abs(measured[:2]).max() < limit + 0.004


def test_clip_action_rejects_bad_input_and_thresholds_the_gripper():
    delta, gripper_open = clip_action([0.1, -0.1, 0.0, 0.7], 0.02)
    assert list(delta) == [0.02, -0.02, 0.0] and gripper_open
    assert clip_action([0, 0, 0, 0.49], 0.02)[1] is False
    with pytest.raises(ValueError, match="4 numbers"):
        clip_action([0.0, 0.0, 0.0], 0.02)
    with pytest.raises(ValueError, match="non-finite"):
        clip_action([np.nan, 0.0, 0.0, 1.0], 0.02)


def test_closing_the_gripper_closes_both_fingers_together():
    with Scene() as scene:
        obs = scene.reset("phone_on_base", 0, render=False)
        assert obs.gripper_open and obs.gripper_opening_m == pytest.approx(0.08, abs=0.002)
        for _ in range(8):
            obs = scene.step([0.0, 0.0, 0.0, 0.0], render=False)
    assert not obs.gripper_open and obs.gripper_opening_m < 0.005
    left, right = obs.joint_pos[7], obs.joint_pos[8]
    assert left == pytest.approx(right, abs=0.002)  # JOINT_GEAR coupling
    assert len(obs.joint_names) == 9 and obs.proprio().shape == (19,)


def test_step_limit_ends_the_episode():
    cfg = load_section("sim", preset="cpu", overrides={"max_steps": 3})
    with Scene(cfg) as scene:
        obs = scene.reset("phone_on_base", 0, render=False)
        assert not obs.done
        for _ in range(3):
            obs = scene.step([0, 0, 0, 1], render=False)
    assert obs.done and not obs.success and obs.step_id == 3


def test_low_poly_robot_is_generated_into_the_cache_dir(tmp_path):
    cfg = load_section("sim", preset="cpu", overrides={"cache_dir": str(tmp_path / "cache")})
    with Scene(cfg) as scene:
        path = scene.robot_urdf
    text = path.read_text()
    assert path.parent == tmp_path / "cache" and "meshes/visual" not in text and "collision/link6.obj" in text


def test_paper_preset_uses_96_pixels():
    assert load_section("sim", preset="paper").resolution == 96
    assert load_section("sim", preset="cpu").resolution == 64


def test_yaw_delta_turns_the_hand_about_world_z():
    with Scene() as scene:
        scene.reset("phone_on_base", 0, render=False)
        yaw0 = scene.robot.grasp_yaw_rad()
        for _ in range(5):
            scene.step([0.0, 0.0, 0.0, 1.0], yaw_delta_rad=1.0, render=False)  # clipped to max_yaw_delta_rad
        for _ in range(10):
            scene.step([0.0, 0.0, 0.0, 1.0], render=False)
        turned = scene.robot.grasp_yaw_rad() - yaw0
    assert turned == pytest.approx(5 * scene.cfg.max_yaw_delta_rad, abs=0.03)


_CHILD = """
import hashlib
from robohorizon_nodes.sim.scene import Scene
with Scene() as scene:
    obs = scene.reset("put_rubbish_in_bin", 5)
    digest = hashlib.sha256()
    for step, action in enumerate(scene.task.expert(scene)):
        obs = scene.step(action)
        if step == 30:
            break
    digest.update(obs.image_stack().tobytes()); digest.update(obs.joint_pos.tobytes())
print(digest.hexdigest())
"""


def test_observations_are_bit_identical_across_processes():
    import hashlib
    import subprocess
    import sys

    child = subprocess.run([sys.executable, "-c", _CHILD], capture_output=True, text=True, timeout=120, check=True)
    with Scene() as scene:
        obs = scene.reset("put_rubbish_in_bin", 5)
        for step, action in enumerate(scene.task.expert(scene)):
            obs = scene.step(action)
            if step == 30:
                break
    digest = hashlib.sha256()
    digest.update(obs.image_stack().tobytes())
    digest.update(obs.joint_pos.tobytes())
    assert child.stdout.strip().splitlines()[-1] == digest.hexdigest()


def test_random_actions_keep_the_hand_inside_the_workspace():
    actions = _random_actions(150, seed=9) * 3  # mostly saturated at the limit
    with Scene() as scene:
        scene.reset("put_rubbish_in_bin", 2, render=False)
        low, high = np.array(scene.cfg.workspace_low_m), np.array(scene.cfg.workspace_high_m)
        for a in actions:
            obs = scene.step(a, render=False)
            assert np.all(np.isfinite(obs.joint_pos)) and np.all(np.isfinite(list(obs.task_state.values())))
            assert np.all(scene.robot.target_m >= low) and np.all(scene.robot.target_m <= high)
            grasp = scene.robot.grasp_position_m()
            assert np.all(grasp >= low - 0.03) and np.all(grasp <= high + 0.03)
