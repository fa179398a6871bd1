"""The one exception type for bad user input: CLIs print its message as a single line and exit non-zero."""


class SLILInputError(ValueError):
    """Bad input named by the file, field or shape at fault (a ``ValueError``, so callers may catch either)."""


class UnknownTaskError(SLILInputError, KeyError):
    """An env id that is not one of the paper's tasks (also a ``KeyError``: a failed lookup by name)."""

    __str__ = SLILInputError.__str__  # KeyError's would print the message in quotes
