"""The one exception type for bad user input: CLIs print its message as a single line and exit non-zero."""


class SLILInputError(ValueError):
    """Bad input named by the file, field or shape at fault (a ``ValueError``, so callers may catch either)."""
