"""The `lstm-planner` command: one sub-command per concern, each defined in its own module.

Every sub-command module exposes ``register(subparsers)``, which adds its parser and sets
``func`` (taking the parsed args, returning an exit code). Errors a user can fix (bad arguments,
unreadable files) are reported as one line on stderr with exit code 2, never a traceback.
"""

from __future__ import annotations

import argparse
import importlib
import sys

# Sub-command modules, in the order `--help` lists them.
SUBCOMMAND_MODULES = (
    "lstm_planner_core.cli_maps",
    "lstm_planner_core.cli_dataset",
    "lstm_planner_core.cli_train",
    "lstm_planner_core.cli_evaluate",
    "lstm_planner_core.cli_plan",
    "lstm_planner_core.cli_benchmark",
)


class UserError(Exception):
    """An error the user can fix; printed as one line, exit code 2."""


def build_parser() -> argparse.ArgumentParser:
    """The top-level parser with every available sub-command registered."""
    parser = argparse.ArgumentParser(
        prog="lstm-planner",
        description="Learn 2-D path planning from OMPL's RRT with a CAE + LSTM network, and "
                    "plan with it (collision-free by check and repair).")
    subparsers = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name in SUBCOMMAND_MODULES:
        try:
            module = importlib.import_module(name)
        except ModuleNotFoundError as exc:
            if exc.name == name:  # not written yet
                continue
            raise
        module.register(subparsers)
    # One help style for every sub-command: defaults said once, never "(default: None)".
    from lstm_planner_core.cli_help import apply_help_formatter
    apply_help_formatter(parser)
    return parser


def main(argv: list[str] | None = None) -> int:
    """Entry point of the console script."""
    parser = build_parser()
    args = parser.parse_args(argv)
    if not getattr(args, "func", None):
        parser.print_help()
        return 2
    try:
        return int(args.func(args) or 0)
    except KeyboardInterrupt:
        print("lstm-planner: interrupted", file=sys.stderr)
        return 130
    except (UserError, ValueError, OSError) as exc:
        print(f"lstm-planner {args.command}: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    # Run through the package module so that `python -m` and the console script share one
    # UserError class.
    from lstm_planner_core.cli import main as _package_main

    sys.exit(_package_main())
