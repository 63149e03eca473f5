"""The QoS profiles of lstm-planner's topics, shared by the nodes and the commands."""

from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

# map_server latches the map: a late subscriber must still get the last one.
MAP_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1,
                     reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.TRANSIENT_LOCAL)
# RViz's pose tools and `ros2 topic pub` publish reliable + volatile.
POSE_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10,
                      reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.VOLATILE)
# Paths are events: reliable, not latched (a late subscriber gets the next plan).
PLAN_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10,
                      reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.VOLATILE)
# The robot's pose as AMCL publishes amcl_pose: reliable and latched, so a late subscriber
# still gets the last pose (a publisher must be transient_local too to match).
ROBOT_POSE_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1,
                            reliability=ReliabilityPolicy.RELIABLE,
                            durability=DurabilityPolicy.TRANSIENT_LOCAL)
# goal_pose: deep enough that a burst of goals reaches the node (which counts and logs the
# goals the newest one preempts) instead of being dropped unseen in the reader's queue.
GOAL_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1000,
                      reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.VOLATILE)
# plan_path requests: concurrent callers' requests wait here until the node takes them (and
# answers each one: planned, or OVERLOADED at once); rmw's default depth 10 dropped the rest.
SERVICE_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=500,
                         reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.VOLATILE)
