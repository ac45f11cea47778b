#!/usr/bin/env bash
# The project's main job: set-up when needed, then reproduce the paper's results
# (scripts/reproduce_paper.py; arguments are passed on).
set -euo pipefail
REPO="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
"$REPO/scripts/setup.sh"
# shellcheck disable=SC1091
source "$REPO/scripts/env.sh"
cd "$REPO"
exec python scripts/reproduce_paper.py "$@"
