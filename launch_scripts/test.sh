#!/usr/bin/env bash
# The test command: sets up .venv/ if needed (no demo), then runs the whole suite.
#   launch_scripts/test.sh [pytest args...]
set -euo pipefail
repo=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
cd "$repo"
bash launch_scripts/setup.sh --no-demo
# Every test process picks its own private domain (tests/conftest.py); this keeps DDS on this host.
export ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST
export ROS_DOMAIN_ID="${ROS_DOMAIN_ID:-$(( 150 + $$ % 50 ))}"
exec .venv/bin/python -m pytest "$@"
