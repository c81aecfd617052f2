"""The error a command raises for a problem the user can fix, and the exit statuses of `carefulness`."""

from __future__ import annotations

EXIT_FAILURE = 1
EXIT_USAGE = 2


class UserError(Exception):
    """A problem the user can fix; printed as one line, exit status 1."""
