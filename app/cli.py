"""The `gripcell` command line: the top-level parser, each subsystem's verbs, one-line errors.

Every verb belongs to a subsystem, whose `commands.register(sub)` adds its parsers and returns its
handlers (app.verbs); this module only collects them.
"""

from __future__ import annotations

import argparse
import os
import sys
from collections.abc import Callable

os.environ.setdefault("RERUN_ANALYTICS", "false")

from app.errors import EXIT_BAD_INPUT, EXIT_INTERRUPTED, BadInput, Interrupted, stop_on_signals
from app.verbs import Handler, Subparsers
from sim_cell.errors import ObjectDataError


def registrars() -> tuple[Callable[[Subparsers], dict[str, Handler]], ...]:
    """Each subsystem's `register`, in `--help` order; imported here, once the signal handlers are in place, so
    that a Ctrl-C while the libraries load is a clean stop too."""
    from app.campaign import commands as campaign_commands
    from app.force import commands as force_commands
    from app.planner import commands as planner_commands
    from app.run import commands as run_commands

    return run_commands.register, force_commands.register, planner_commands.register, campaign_commands.register


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> None:  # one line, exit 2, no usage dump
        print(f"gripcell: {message}", file=sys.stderr)
        raise SystemExit(EXIT_BAD_INPUT)


def build() -> tuple[argparse.ArgumentParser, dict[str, Handler]]:
    """The `gripcell` parser with every subsystem's verbs, and each verb's handler."""
    parser = _Parser(prog="gripcell", description="Closed-loop grasping in a PyBullet cell, recorded to Rerun.")
    sub: Subparsers = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)
    handlers: dict[str, Handler] = {}
    for register in registrars():
        handlers |= register(sub)
    return parser, handlers


def build_parser() -> argparse.ArgumentParser:
    """The `gripcell` parser."""
    return build()[0]


def main(argv: list[str] | None = None) -> int:
    stop_on_signals()
    try:
        parser, handlers = build()
        args = parser.parse_args(argv)
        if getattr(args, "json", False):
            _keep_stdout_for_json()
        return handlers[args.command](args)
    except (BadInput, ObjectDataError) as err:  # the object catalog reads its data file when it is first imported
        print(f"gripcell: {err}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except Interrupted as sig:
        print(f"gripcell: stopped by {sig}", file=sys.stderr)
        return sig.exit_code
    except KeyboardInterrupt:  # SIGINT before the handler was installed
        print("gripcell: stopped by SIGINT", file=sys.stderr)
        return EXIT_INTERRUPTED


def _keep_stdout_for_json() -> None:
    """Standard output carries only the JSON result: anything native code prints (PyBullet's loader, its
    warnings) goes to standard error, whose descriptor takes stdout's place; Python's prints keep the real one."""
    try:
        if sys.stdout.fileno() != 1:
            return
    except (AttributeError, OSError, ValueError):  # a captured stdout (a test calling main) has no descriptor
        return
    sys.stdout.flush()
    real = os.dup(1)
    os.dup2(2, 1)
    sys.stdout = os.fdopen(real, "w", buffering=1)


if __name__ == "__main__":
    sys.exit(main())
