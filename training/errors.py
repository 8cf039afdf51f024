"""Errors that mean "the user gave bad input": the CLI prints them on one line and exits 2."""

__all__ = ["InputError"]


class InputError(ValueError):
    """Bad command-line input (file, flag or value); ``str()`` is the whole message."""
