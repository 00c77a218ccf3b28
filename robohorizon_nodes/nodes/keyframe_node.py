"""keyframe_node: keyframe discovery and key-horizon segmentation as a service (paper §3.3).

Service ``~/segment`` (SegmentKeyframes, default /robohorizon/keyframe_node/segment): names a stored episode
(``store_dir`` + ``episode_index``) or carries ``joint_vel`` (T x joint_dim, row-major) and ``gripper_open`` (T)
inline (``episode_index = -1``); answers the keyframes and the inclusive frame span of every key-horizon.
Parameters: the ``sense`` config section (``preset`` and every SenseConfig field, ros/params.py), of which the
segmenter reads ``keyframe_vel_threshold``, ``keyframe_stop_buffer``, ``keyframe_velocity_columns`` and
``include_initial_horizon``. Inline requests with a non-finite joint velocity or a gripper value other than
0/1 are answered ``ok=false`` with the reason.
The algorithm is ``robohorizon_nodes.sense.keyframes.KeyHorizonSegmenter``; this file only converts.
"""

from __future__ import annotations

import array
import sys

import numpy as np
from rclpy.node import Node

from robohorizon_msgs.srv import SegmentKeyframes
from robohorizon_nodes import graph_names
from robohorizon_nodes.ros.node_main import run_node
from robohorizon_nodes.ros.params import declare_section
from robohorizon_nodes.sense.keyframes import KeyHorizonSegmenter, check_trajectory


class KeyframeNode(Node):
    def __init__(self, **kwargs):
        super().__init__("keyframe_node", namespace=kwargs.pop("namespace", graph_names.DEFAULT_NAMESPACE), **kwargs)
        self.segmenter = KeyHorizonSegmenter.from_config(declare_section(self, "sense"))
        self.create_service(SegmentKeyframes, graph_names.SEGMENT_KEYFRAMES_SERVICE, self.on_segment)
        self.get_logger().info(f"keyframe_node ready: vel_threshold={self.segmenter.vel_threshold} "
                               f"stop_buffer={self.segmenter.stop_buffer}")

    def _arrays(self, req: SegmentKeyframes.Request) -> tuple[np.ndarray, np.ndarray]:
        if req.episode_index >= 0:
            from robohorizon_nodes.data.episode_store import EpisodeStore  # noqa: PLC0415

            ep = EpisodeStore(req.store_dir, create=False).load(int(req.episode_index))
            check_trajectory(ep.joint_vel, ep.gripper_open)
            return ep.joint_vel, ep.gripper_open
        gripper = np.asarray(req.gripper_open, np.float32)
        vel = np.asarray(req.joint_vel, np.float32)
        if len(gripper) == 0:
            raise ValueError("inline request with no frames (gripper_open is empty)")
        if req.joint_dim == 0 or vel.size != len(gripper) * req.joint_dim:
            raise ValueError(f"joint_vel has {vel.size} values; expected T x joint_dim = "
                             f"{len(gripper)} x {req.joint_dim}")
        vel = vel.reshape(len(gripper), req.joint_dim)
        check_trajectory(vel, gripper)
        return vel, gripper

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
