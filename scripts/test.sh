#!/usr/bin/env bash
# The project's test command: set-up when needed (idempotent, about a second when
# nothing changed), then pytest in the venv with the ROS 2 environment. Arguments go to
# pytest, e.g. ./scripts/test.sh -m "not slow" or ./scripts/test.sh tests/unit/test_plant.py
# pytest's exit 5 ("no tests collected") is turned into a failure.
set -euo pipefail
REPO="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
"$REPO/scripts/setup.sh"
# shellcheck disable=SC1091
source "$REPO/scripts/env.sh"
cd "$REPO"
# a clean shared-memory start: Fast DDS files that killed processes left (shm_clean.py)
python3 "$REPO/scripts/shm_clean.py" || true
set +e
timeout -s INT "${NCTF_TEST_TIMEOUT:-3600}" python -m pytest "$@"
rc=$?
set -e
if [ "$rc" -eq 5 ]; then
  echo "test.sh: pytest collected no tests; that is a failure" >&2
  exit 1
fi
exit "$rc"
