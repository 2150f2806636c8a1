"""Every verb's ``--help`` in one shape: its purpose, its options with their defaults, an
example, and the exit codes it can end with (from `rig.errors`, the one place they are
defined)."""

from __future__ import annotations

import argparse
from collections.abc import Sequence
from typing import Any

from rig.errors import (
    EXIT_ENVIRONMENT,
    EXIT_FAULTED,
    EXIT_INTERNAL,
    EXIT_INTERRUPTED,
    EXIT_INVALID,
    EXIT_OK,
)

#: What each exit code means to the person who typed the command.
EXIT_MEANING = {
    EXIT_OK: "done (valid, served)",
    EXIT_FAULTED: "the run stopped on a fault, or the daemon refused the request",
    EXIT_INVALID: "bad input: protocol, rig config, arguments, a missing or damaged file",
    EXIT_ENVIRONMENT: "the world: no daemon, an instrument that does not answer, a full "
                      "disk",
    EXIT_INTERRUPTED: "interrupted (Ctrl-C, SIGTERM): the rig is safe, the run resumable",
    EXIT_INTERNAL: "a bug in sonorig: the message says where its details are",
}


class Formatter(argparse.RawDescriptionHelpFormatter):
    """Each option's default after its help (unless the help says it, or there is none
    to say); the description and epilog kept as written."""

    def _get_help_string(self, action: argparse.Action) -> str | None:
        text = action.help or ""
        default = action.default
        if (default is None or default is False or default == argparse.SUPPRESS
                or "default" in text
                or not action.option_strings):
            return text
        return f"{text} (default: {default})"


def epilog(examples: Sequence[str], exits: Sequence[int]) -> str:
    lines = ["examples:", *(f"  {e}" for e in examples), "", "exit codes:"]
    lines += [f"  {code:>3}  {EXIT_MEANING[code]}" for code in (*exits, EXIT_INTERNAL)]
    return "\n".join(lines)


def verb(sub: Any, name: str, purpose: str, *, examples: Sequence[str],
         exits: Sequence[int] = (EXIT_OK, EXIT_INVALID), details: str = "",
         **kwargs: Any) -> argparse.ArgumentParser:
    """A subcommand whose help says what it is for, its defaults, an example and its exit
    codes (a bug's code is always listed)."""
    description = purpose[0].upper() + purpose[1:] + "." + (f"\n\n{details}" if details else "")
    return sub.add_parser(name, help=purpose, description=description,
                          epilog=epilog(examples, exits), formatter_class=Formatter, **kwargs)
