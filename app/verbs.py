"""What a subsystem's `register` hands the command line: a handler per verb, and verbs dispatched by target.

Each subpackage (app.run, app.force, app.planner) has a `commands.register(sub)` that adds its verbs
to the `gripcell` subparsers and returns {verb: handler}; app.cli only calls them. A verb whose first
argument names a target (`bench fragile`, `eval planner`) is one parser whose handler is a `ByTarget`,
so each target's handler stays in the subsystem that owns it.
"""

from __future__ import annotations

import argparse
from collections.abc import Callable, Mapping
from dataclasses import dataclass

Handler = Callable[[argparse.Namespace], int]  # a verb's handler: parsed arguments in, exit code out
Subparsers = argparse._SubParsersAction  # what `add_subparsers` returns, for type hints


@dataclass(frozen=True)
class ByTarget:
    """The handler of a verb whose `what` argument names its target: each target's handler by name."""

    targets: Mapping[str, Handler]  # target name (the `what` choice) -> its handler

    def __call__(self, args: argparse.Namespace) -> int:
        return self.targets[args.what](args)


def int_in(low: int, high: int) -> Callable[[str], int]:
    """An argparse type: a whole number within [low, high], else one line naming the range."""

    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected a whole number in [{low}, {high}], got {text[:40]!r}") from None
        if not low <= value <= high:
            raise argparse.ArgumentTypeError(f"expected a whole number in [{low}, {high}], got {value}")
        return value

    return parse


def number_in(low: float, high: float, low_open: bool = False) -> Callable[[str], float]:
    """An argparse type: a finite number in [low, high] (in (low, high] when low_open), else one line naming it."""
    shown = f"{'(' if low_open else '['}{low:g}, {high:g}]"

    def parse(text: str) -> float:
        try:
            value = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected a number in {shown}, got {text[:40]!r}") from None
        if not (low < value if low_open else low <= value) or not value <= high:  # NaN fails every comparison
            raise argparse.ArgumentTypeError(f"expected a number in {shown}, got {value:g}")
        return value

    return parse


def add_engine_arguments(parser: argparse.ArgumentParser, workers: int = 2) -> None:
    """--workers and --ray [ADDRESS]: where a batch of runs goes (app/campaign/engine.py)."""
    parser.add_argument("--workers", type=int_in(1, 1024), default=workers, help="parallel runs (processes, or Ray CPUs "
                        "of a local cluster)")
    parser.add_argument("--ray", nargs="?", const=True, default=None, metavar="ADDRESS",
                        help="run on a Ray cluster: the one at ADDRESS, or a local one started here")
