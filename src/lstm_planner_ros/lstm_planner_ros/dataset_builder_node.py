"""Placeholder for the dataset_builder_node (the ROS issue fills it in)."""

import sys


def main() -> int:
    """Entry point."""
    print("dataset_builder_node: not implemented yet", file=sys.stderr)
    return 1


if __name__ == "__main__":
    sys.exit(main())
