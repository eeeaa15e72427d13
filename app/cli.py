"""The `gripcell` command line: the top-level parser, each subsystem's verbs, one-line errors.

Every verb belongs to a subsystem, whose `commands.register(sub)` adds its parsers and returns its
handlers (app.verbs); this module only collects them.
"""

from __future__ import annotations

import argparse
import os
import sys

os.environ.setdefault("RERUN_ANALYTICS", "false")

from app.errors import EXIT_BAD_INPUT, BadInput
from app.force import commands as force_commands
from app.planner import commands as planner_commands
from app.run import commands as run_commands
from app.verbs import Handler, Subparsers
from sim_cell.errors import ObjectDataError

REGISTRARS = (run_commands.register, force_commands.register, planner_commands.register)  # in `--help` order


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> None:  # one line, exit 2, no usage dump
        print(f"gripcell: {message}", file=sys.stderr)
        raise SystemExit(EXIT_BAD_INPUT)


def build() -> tuple[argparse.ArgumentParser, dict[str, Handler]]:
    """The `gripcell` parser with every subsystem's verbs, and each verb's handler."""
    parser = _Parser(prog="gripcell", description="Closed-loop grasping in a PyBullet cell, recorded to Rerun.")
    sub: Subparsers = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)
    handlers: dict[str, Handler] = {}
    for register in REGISTRARS:
        handlers |= register(sub)
    return parser, handlers


def build_parser() -> argparse.ArgumentParser:
    """The `gripcell` parser."""
    return build()[0]


def main(argv: list[str] | None = None) -> int:
    parser, handlers = build()
    args = parser.parse_args(argv)
    try:
        return handlers[args.command](args)
    except BadInput as err:
        print(f"gripcell: {err}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except ObjectDataError as err:  # the object catalog reads its data file when it is first imported
        print(f"gripcell: {err}", file=sys.stderr)
        return EXIT_BAD_INPUT


if __name__ == "__main__":
    sys.exit(main())
