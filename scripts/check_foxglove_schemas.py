#!/usr/bin/env python3
"""Parse every ros2msg schema of a bag (or of the installed types) with Foxglove's own
parser, @foxglove/rosmsg, as the Foxglove app does when it opens an MCAP file.

    mkdir -p /tmp/fgcheck && (cd /tmp/fgcheck && npm install @foxglove/rosmsg@5.0.5)
    python scripts/check_foxglove_schemas.py --node-modules /tmp/fgcheck/node_modules BAG
    python scripts/check_foxglove_schemas.py --node-modules ... --installed   # no bag

Needs Node.js (20 here) and the npm package in a scratch folder outside the repository
(it is not a project dependency). Prints one line per schema and exits 1 if any fails.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
from pathlib import Path

_JS = r"""
const { parse } = require("@foxglove/rosmsg");
const schemas = JSON.parse(require("fs").readFileSync(0, "utf8"));
let bad = 0;
for (const [name, text] of Object.entries(schemas)) {
  try {
    const defs = parse(text, { ros2: true });
    console.log(`ok   ${name}: ${defs.length} definitions`);
  } catch (e) {
    bad += 1;
    console.log(`FAIL ${name}: ${e.message}`);
  }
}
process.exit(bad ? 1 : 0);
"""


def bag_schemas(bag: Path) -> dict[str, str]:
    from mcap.reader import make_reader

    mcaps = sorted(bag.glob("*.mcap")) if bag.is_dir() else [bag]
    out: dict[str, str] = {}
    for path in mcaps:
        with open(path, "rb") as fh:
            summary = make_reader(fh).get_summary()
            for s in summary.schemas.values():
                out[s.name] = s.data.decode("utf-8")
    return out


def installed_schemas() -> dict[str, str]:
    from nctf_bringup.bag import schemas
    from nctf_bringup.bag.recording import DEFAULT_TOPICS

    return {s.type: schemas.message_definition(s.type) for s in DEFAULT_TOPICS.values()}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("bag", nargs="?", type=Path, help="bag folder or .mcap file")
    ap.add_argument("--installed", action="store_true",
                    help="the schemas the recorder would write now, instead of a bag's")
    ap.add_argument("--node-modules", required=True, type=Path,
                    help="node_modules folder holding @foxglove/rosmsg")
    args = ap.parse_args()
    if args.installed == (args.bag is not None):
        ap.error("give a bag or --installed")
    found = installed_schemas() if args.installed else bag_schemas(args.bag)
    if not found:
        print("no schemas found", file=sys.stderr)
        return 1
    run = subprocess.run(["node", "-e", _JS], input=json.dumps(found), text=True,
                         env={"NODE_PATH": str(args.node_modules.resolve()), "PATH":
                              "/usr/local/bin:/usr/bin:/bin"}, timeout=120)
    return run.returncode


if __name__ == "__main__":
    raise SystemExit(main())
