"""Errors of the learned force sources that the command line reports in one line (no torch import)."""


class WeightsError(Exception):
    """A missing, corrupt or mismatched weight file (one-line message)."""
