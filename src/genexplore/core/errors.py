"""The one error type for bad input.

Anything a user hands genexplore (a map file, a checkpoint, a config field, a command-line
option) that is malformed or out of range raises :class:`InputError`, with a message that names
the file or field, the bad value and what is allowed.  It subclasses ``ValueError`` so API
callers that catch ``ValueError`` keep working.  The command line turns an ``InputError`` (and
the operating system's file errors) into one line on stderr and exit code 2; every other
exception is a bug in genexplore and keeps its traceback.
"""

from __future__ import annotations


class InputError(ValueError):
    """Bad input from the user: one line naming the file or field; CLI exit code 2."""


class DataError(InputError):
    """A damaged or inconsistent file (a failed checksum, a missing chunk, a truncated checkpoint)."""
