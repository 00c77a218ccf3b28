"""QoS profiles of the graph's topics, in one place so publishers and subscribers agree (the topic names:
``robohorizon_nodes.graph_names``).

Lock-step topics are RELIABLE with a deep KEEP_LAST history: FINDINGS measured 2-4% loss at the default depth 10
at 600-1000 Hz, none at depth 100. Policy weights are TRANSIENT_LOCAL so an actor that starts late still gets the
latest weights.
"""

from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

LOCKSTEP = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=100, reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.VOLATILE)
EPISODES = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=50, reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.VOLATILE)
LATCHED = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1, reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.TRANSIENT_LOCAL)
