"""keyframe_node: keyframe discovery and key-horizon segmentation as a service (paper §3.3).

Service ``~/segment`` (SegmentKeyframes, default /robohorizon/keyframe_node/segment): names a stored episode
(``store_dir`` + ``episode_index``) or carries ``joint_vel`` (T x joint_dim, row-major) and ``gripper_open`` (T)
inline (``episode_index = -1``); answers the keyframes and the inclusive frame span of every key-horizon.
Parameters: ``preset`` (config/sense.yaml), ``vel_threshold`` and ``stop_buffer`` (negative = the preset's).
The algorithm is ``robohorizon_nodes.sense.keyframes.KeyHorizonSegmenter``; this file only converts.
"""

from __future__ import annotations

import array
import sys

import numpy as np
from rclpy.node import Node

from robohorizon_msgs.srv import SegmentKeyframes
from robohorizon_nodes import graph_names
from robohorizon_nodes.config import load_section
from robohorizon_nodes.ros.node_main import run_node
from robohorizon_nodes.sense import config as _sense_config  # noqa: F401  (registers "sense")
from robohorizon_nodes.sense.keyframes import KeyHorizonSegmenter


class KeyframeNode(Node):
    def __init__(self, **kwargs):
        super().__init__("keyframe_node", namespace=kwargs.pop("namespace", graph_names.DEFAULT_NAMESPACE), **kwargs)
        self.declare_parameter("preset", "cpu")
        self.declare_parameter("vel_threshold", -1.0)
        self.declare_parameter("stop_buffer", -1)
        preset = self.get_parameter("preset").value
        overrides = {}
        if self.get_parameter("vel_threshold").value >= 0:
            overrides["keyframe_vel_threshold"] = float(self.get_parameter("vel_threshold").value)
        if self.get_parameter("stop_buffer").value >= 0:
            overrides["keyframe_stop_buffer"] = int(self.get_parameter("stop_buffer").value)
        self.segmenter = KeyHorizonSegmenter.from_config(load_section("sense", preset=preset, overrides=overrides))
        self.create_service(SegmentKeyframes, graph_names.SEGMENT_KEYFRAMES_SERVICE, self.on_segment)
        self.get_logger().info(f"keyframe_node ready: vel_threshold={self.segmenter.vel_threshold} "
                               f"stop_buffer={self.segmenter.stop_buffer}")

    def _arrays(self, req: SegmentKeyframes.Request) -> tuple[np.ndarray, np.ndarray]:
        if req.episode_index >= 0:
            from robohorizon_nodes.data.episode_store import EpisodeStore  # noqa: PLC0415

            ep = EpisodeStore(req.store_dir, create=False).load(int(req.episode_index))
            return ep.joint_vel, ep.gripper_open
        gripper = np.asarray(req.gripper_open, np.float32)
        vel = np.asarray(req.joint_vel, np.float32)
        if len(gripper) == 0:
            raise ValueError("inline request with no frames (gripper_open is empty)")
        if req.joint_dim == 0 or vel.size != len(gripper) * req.joint_dim:
            raise ValueError(f"joint_vel has {vel.size} values; expected T x joint_dim = "
                             f"{len(gripper)} x {req.joint_dim}")
        return vel.reshape(len(gripper), req.joint_dim), gripper

    def on_segment(self, req: SegmentKeyframes.Request, res: SegmentKeyframes.Response) -> SegmentKeyframes.Response:
        try:
            keyframes, horizons = self.segmenter.segment(*self._arrays(req))
        except (ValueError, IndexError, OSError, RuntimeError) as exc:
            res.ok, res.message = False, str(exc)
            return res
        res.keyframes = array.array("I", keyframes)
        res.horizon_start = array.array("I", [h.start for h in horizons])
        res.horizon_end = array.array("I", [h.end for h in horizons])
        res.ok, res.message = True, f"{len(keyframes)} keyframes, {len(horizons)} key-horizons"
        return res


def main(argv=None) -> int:
    return run_node(KeyframeNode, argv)


if __name__ == "__main__":
    sys.exit(main())
