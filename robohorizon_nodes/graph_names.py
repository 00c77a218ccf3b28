"""Names of the graph's topics, services and message types, in one place (no ROS import: MCAP writing uses them too).

Topic names are relative: nodes live in the namespace ``/robohorizon`` by default (so ``observation`` resolves to
``/robohorizon/observation``); a namespaced sim+actor pair (``--ros-args -r __ns:=/robohorizon/pair3``) gets its
own lock-step topics without code changes. Services named ``~/x`` are private to their node
(``/robohorizon/reward_node/generate``).
"""

from __future__ import annotations

DEFAULT_NAMESPACE = "/robohorizon"

OBSERVATION_TOPIC = "observation"     # MultiViewObservation, sim/playback -> actor, reward, recorder
ACTION_TOPIC = "action"               # Action, actor -> sim/playback
REWARD_TOPIC = "reward"               # StepReward, reward_node -> recorder, replay
EPISODE_TOPIC = "episode"             # EpisodeChunk, actor -> replay
POLICY_TOPIC = "policy"               # PolicyWeights, learner -> actors (latched)

RESET_SERVICE = "reset"                           # Reset, on the sim / playback driver
GENERATE_REWARD_SERVICE = "~/generate"            # GenerateReward, on reward_node
SEGMENT_KEYFRAMES_SERVICE = "~/segment"           # SegmentKeyframes, on keyframe_node
REPLAY_INSERT_SERVICE = "~/insert"                # InsertChunk, on replay_node (/robohorizon/replay_node/insert)
REPLAY_SAMPLE_SERVICE = "~/sample"                # SampleBatch, on replay_node (/robohorizon/replay_node/sample)
REPLAY_STATS_SERVICE = "~/stats"                  # std_srvs/Trigger, on replay_node: counters as JSON
GET_WEIGHTS_SERVICE = "~/get_weights"             # GetWeights, on learner_node

# The global nodes' names as the namespaced actor pairs (/robohorizon/pair<i>) reach them.
REPLAY_INSERT = "/robohorizon/replay_node/insert"
REPLAY_SAMPLE = "/robohorizon/replay_node/sample"
LEARNER_GET_WEIGHTS = "/robohorizon/learner_node/get_weights"
POLICY = "/robohorizon/policy"                    # PolicyWeights, RELIABLE + TRANSIENT_LOCAL, depth 1 (qos.LATCHED)


OBSERVATION_TYPE = "robohorizon_msgs/msg/MultiViewObservation"
ACTION_TYPE = "robohorizon_msgs/msg/Action"
REWARD_TYPE = "robohorizon_msgs/msg/StepReward"
EPISODE_CHUNK_TYPE = "robohorizon_msgs/msg/EpisodeChunk"


def absolute(name: str, namespace: str = DEFAULT_NAMESPACE) -> str:
    """``"observation"`` -> ``"/robohorizon/observation"`` (what a recording or ``ros2 topic`` shows)."""
    return name if name.startswith("/") else f"{namespace.rstrip('/')}/{name}"


def pair_namespace(index: int) -> str:
    """Namespace of actor pair ``index`` (its sim_node, reward_node and actor_node): ``/robohorizon/pair<i>``."""
    if index < 0:
        raise ValueError(f"pair index must be >= 0, got {index}")
    return f"{DEFAULT_NAMESPACE}/pair{index}"


EVAL_PAIR_NAMESPACE = f"{DEFAULT_NAMESPACE}/eval"   # the optional evaluation pair (graph_spec: sim_eval, actor_eval)
