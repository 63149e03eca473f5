"""Placeholder for the planner_node (the ROS issue fills it in)."""

import sys


def main() -> int:
    """Entry point."""
    print("planner_node: not implemented yet", file=sys.stderr)
    return 1


if __name__ == "__main__":
    sys.exit(main())
