"""The player's two kinds of failure and its exit codes."""

EXIT_OK, EXIT_FAILED, EXIT_BAD_INPUT = 0, 1, 2


class BadInput(Exception):
    """Bad script, fleet file or option; the message names the file and the key. Exit 2."""


class PlayError(Exception):
    """The stack cannot be reached or was lost. Exit 1."""
