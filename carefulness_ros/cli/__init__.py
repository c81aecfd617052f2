"""Command line: `carefulness <command>`; each command parses its arguments and calls a plain function."""
