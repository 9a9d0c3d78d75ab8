"""The one exception family of showctl.

Every failure that a user can cause or must act on is raised as a :class:`ShowctlError` (or a
subclass). Only ``showctl.cli`` turns these into messages and exit codes.
"""

from __future__ import annotations


class ShowctlError(Exception):
    """Base of all showctl errors. ``exit_code`` is what the CLI exits with."""

    exit_code: int = 1


class ShowFileError(ShowctlError, ValueError):
    """A show file is missing, unreadable or invalid.

    Parameters
    ----------
    messages
        One-line messages ``FILE:LINE: field.path: expected ..., got ...``, sorted by line.
    """

    exit_code = 2

    def __init__(self, messages: list[str]) -> None:
        self.messages = list(messages)
        super().__init__("\n".join(self.messages))


class UsageError(ShowctlError, ValueError):
    """A command-line argument is malformed (bad SPEC, bad --set, ...)."""

    exit_code = 2


class GainError(ShowctlError, ValueError):
    """Controller gains do not stabilise the show's graph."""

    exit_code = 1


class SafetyError(ShowctlError):
    """A show or a fleet failed its safety checks; nothing may be armed."""

    exit_code = 1


class LinkError(ShowctlError, ConnectionError):
    """A MAVLink link or vehicle failed (timeout, refusal, lost vehicle)."""

    exit_code = 1


class AbortedError(ShowctlError):
    """The operator aborted (Ctrl-C, SIGTERM, declined confirmation)."""

    exit_code = 130
