"""Exit codes and the one-line error every command reports bad input with."""

EXIT_OK, EXIT_FAILED, EXIT_BAD_INPUT, EXIT_INTERRUPTED = 0, 1, 2, 130


class BadInput(Exception):
    """Input the command cannot use: printed as one line, exit 2."""
