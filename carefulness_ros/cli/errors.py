"""The error a command raises for a problem the user can fix, and the exit statuses of `carefulness`."""

from __future__ import annotations

EXIT_FAILURE = 1
EXIT_USAGE = 2


class UserError(Exception):
    """A problem the user can fix; printed as one line, exit status 1."""

    exit_status = EXIT_FAILURE


class UsageError(UserError):
    """An option's value cannot be used (e.g. a --params file the nodes would refuse); exit status 2, as argparse's
    usage errors."""

    exit_status = EXIT_USAGE
