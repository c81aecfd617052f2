"""`python -m carefulness_ros.cli` is the `carefulness` command."""

from carefulness_ros.cli.main import main

main()
