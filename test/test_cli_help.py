"""`lstm-planner ... --help` of every sub-command: each default said once, none that says
nothing ("(default: None)"), and no promise of an output file that is never written."""

from __future__ import annotations

import argparse
import re

import pytest

from lstm_planner_core.cli import build_parser


def _parsers(parser: argparse.ArgumentParser, prefix: str = "") -> list[tuple[str, object]]:
    found = [(prefix, parser)]
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            for name, sub in action.choices.items():
                found += _parsers(sub, f"{prefix} {name}".strip())
    return found


PARSERS = _parsers(build_parser())


def test_every_sub_command_is_walked():
    names = {name for name, _ in PARSERS}
    assert {"plan", "benchmark", "evaluate table3", "train lstm", "dataset build"} <= names


@pytest.mark.parametrize("name, parser", PARSERS, ids=[n or "lstm-planner" for n, _ in PARSERS])
def test_help_says_each_default_once_and_never_none(name, parser):
    text = parser.format_help()
    flat = re.sub(r"\s+", " ", text)
    for silent in ("(default: None)", "(default: False)", "(default: )"):
        assert silent not in flat, f"{name}: {silent}"
    # One option's help: from its flag to the next flag at the start of a line.
    options = text.split("\noptions:\n", 1)[-1]
    for block in re.split(r"\n  (?=-)", options):
        assert block.lower().count("default") <= 1, f"{name}: {block}"


def test_evaluate_help_names_only_files_it_writes():
    text = dict(PARSERS)["evaluate"].format_help()
    assert "latency.json" not in text and "lengths.json" not in text
    assert "runs/eval/<protocol>/" in text
