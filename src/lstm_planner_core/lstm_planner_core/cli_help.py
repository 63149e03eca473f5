"""Help text of the command-line tools: each option's default, said once and only when it says
something.

:class:`DefaultsHelpFormatter` is argparse's ArgumentDefaultsHelpFormatter without its two
faults: it prints "(default: None)" (or "(default: False)", "(default: )") for options whose
absence means something the help already says, and it adds a second default to help that names
its own ("default: the model's setting"). :func:`apply_help_formatter` sets it on a parser and
every sub-command parser below it.
"""

from __future__ import annotations

import argparse

# Defaults that say nothing a reader can use ("unset"), never printed.
_SILENT_DEFAULTS = (None, "", False, argparse.SUPPRESS)


class DefaultsHelpFormatter(argparse.RawDescriptionHelpFormatter):
    """Descriptions kept as written; " (default: X)" added only where X is informative and the
    help does not already speak of its default."""

    def _get_help_string(self, action: argparse.Action) -> str:
        text = action.help or ""
        if "default" in text.lower() or "%(default)" in text:
            return text
        default = action.default
        if any(default is d or (type(default) is type(d) and default == d)
               for d in _SILENT_DEFAULTS):
            return text
        if isinstance(default, (list, tuple)) and not default:
            return text
        if not action.option_strings and action.nargs not in (argparse.OPTIONAL,
                                                              argparse.ZERO_OR_MORE):
            return text
        return f"{text} (default: %(default)s)"


def apply_help_formatter(parser: argparse.ArgumentParser,
                         formatter: type[argparse.HelpFormatter] = DefaultsHelpFormatter
                         ) -> None:
    """Use ``formatter`` for ``parser`` and, recursively, for all its sub-command parsers."""
    parser.formatter_class = formatter
    for action in parser._actions:  # argparse has no public walk over sub-parsers
        if isinstance(action, argparse._SubParsersAction):
            for sub in set(action.choices.values()):
                apply_help_formatter(sub, formatter)


__all__ = ["DefaultsHelpFormatter", "apply_help_formatter"]
