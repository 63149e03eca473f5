"""The dataset-builder node's backend parameters: where its builds plan their maps.

``backend`` (``local``: the process pool, the default; ``ray``: one Ray task per map) and
``ray_address`` (empty: a local Ray instance per build, sized to the goal's ``workers``;
``HOST:6379``, ``ray://HOST:10001`` or ``auto``: a running cluster) become the core's
:class:`lstm_planner_core.dataset_ray.BuildBackend`. Both are read-only (start-up) parameters;
a goal's cancel stops a Ray build as it stops the pool (the tasks in flight are cancelled,
finished shards stay and the same goal resumes).
"""

from __future__ import annotations

from rcl_interfaces.msg import ParameterDescriptor, ParameterType
from rclpy.node import Node

from lstm_planner_core.dataset_ray import BACKENDS, BuildBackend


def declare_build_backend(node: Node) -> BuildBackend:
    """Declare ``backend`` and ``ray_address`` on ``node``; their BuildBackend.

    Raises:
        ValueError: an unknown backend, or an address without the ray backend.
    """
    kind = node.declare_parameter("backend", "local", ParameterDescriptor(
        type=ParameterType.PARAMETER_STRING, read_only=True,
        description="Where builds plan their maps: local = a process pool on this machine; "
                    "ray = one Ray task per map (the same dataset, byte for byte).",
        additional_constraints=f"one of {', '.join(BACKENDS)}")).value
    address = node.declare_parameter("ray_address", "", ParameterDescriptor(
        type=ParameterType.PARAMETER_STRING, read_only=True,
        description="With backend ray: the cluster to use (HOST:6379 of `ray start --head`, "
                    "ray://HOST:10001 or auto); empty = a local Ray instance per build with "
                    "the goal's workers as CPUs.")).value
    return BuildBackend(kind=str(kind), address=str(address))


__all__ = ["declare_build_backend"]
