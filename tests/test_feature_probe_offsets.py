"""benchmarks/feature_probe.py --offset: the object - gripper offset is expressed in the front camera's right / up /
depth axes, so an offset along the optical axis scores as depth alone and a sideways one as right alone."""

from __future__ import annotations

import importlib.util

import numpy as np

from robohorizon_nodes.config import load_section
from tests.ros_harness import ROOT

_spec = importlib.util.spec_from_file_location("feature_probe", ROOT / "benchmarks" / "feature_probe.py")
feature_probe = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(feature_probe)


class _Episode:
    def __init__(self, columns: dict[str, np.ndarray]):
        self.columns = columns

    def state_column(self, name: str) -> np.ndarray:
        return self.columns[name]


def test_offsets_split_into_the_front_cameras_right_up_and_depth():
    cam = load_section("sim", preset="cpu").front_camera
    axes = feature_probe.camera_axes(cam.eye_m, cam.target_m)
    np.testing.assert_allclose(axes @ axes.T, np.eye(3), atol=1e-12)
    assert abs(axes[0, 2]) < 1e-12 and axes[1, 2] > 0          # right is level, up points up
    fwd = np.subtract(cam.target_m, cam.eye_m) / np.linalg.norm(np.subtract(cam.target_m, cam.eye_m))
    gripper = np.array([0.0, 0.05, 0.80])
    objects = np.stack([gripper + 0.1 * fwd, gripper + 0.1 * axes[0], gripper + 0.1 * axes[1]])
    cols = {f"gripper.{c}": np.full(3, gripper[i]) for i, c in enumerate("xyz")}
    cols.update({f"cube.{c}": objects[:, i] for i, c in enumerate("xyz")})
    got = feature_probe.offset_targets(_Episode(cols), "cube", axes)
    np.testing.assert_allclose(got, [[0, 0, 0.1], [0.1, 0, 0], [0, 0.1, 0]], atol=1e-9)
