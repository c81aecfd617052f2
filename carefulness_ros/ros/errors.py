"""How a node process reports that it cannot start, and the exit status its launcher recognises."""

from __future__ import annotations

# A node process that could not start (bad parameter, missing model) exits with sysexits' EX_CONFIG; the
# launcher then stops the graph instead of restarting it, however long the start took.
EXIT_CANNOT_START = 78


class StartupError(Exception):
    """A node cannot start (bad parameter, missing model); printed as one line, exit EXIT_CANNOT_START."""
