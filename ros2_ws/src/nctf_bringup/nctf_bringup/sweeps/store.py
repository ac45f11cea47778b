"""The results file of one sweep: a YAML stream that is appended to as tasks finish.

Format (docs/sweeps.md): a few ``#`` comment lines, then one YAML document per line,
each written as ``--- `` followed by a JSON object (JSON is YAML's flow style, so
``yaml.safe_load_all`` reads the file, and so does a line-by-line JSON reader):

- the first document is the header: ``format``, ``sweep``, ``study``, ``meta`` and
  ``tasks`` (key, kind, digest, params, needs of every task, in the sweep's order);
- every further document is one finished task: ``key``, ``kind``, ``digest``,
  ``params``, ``status`` ("ok" or "failed"), then ``result`` (the core function's
  dataclass as a mapping, SI units) or ``error`` and ``traceback``, and ``elapsed_s`` and
  ``worker``.

Non-finite floats are the strings "nan", "inf", "-inf". Each document is written with
one ``write`` and flushed, so an interrupted sweep leaves at most one truncated last
line, which the reader drops. A finished sweep rewrites the file in task order, so two
runs of the same sweep give the same file but for ``elapsed_s`` and ``worker``.
"""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any

from .tasks import FORMAT, Sweep, plain

__all__ = ["SweepFile", "read_sweep_file"]

_COMMENT = (
    "# nctf_bringup.sweeps results file ({fmt}): a YAML stream, one document per line\n"
    "# (--- then a JSON object). First the header (the sweep's tasks), then one document\n"
    "# per finished task in completion order (task order once the sweep is complete).\n"
    "# SI units; non-finite floats are the strings nan, inf, -inf. See docs/sweeps.md.\n"
)


def _json(v: Any) -> str:
    """JSON text of plain data whose floats YAML 1.1 (PyYAML) also reads as floats: it
    wants a dot in the mantissa, so 1e-06 is written 1.0e-06 (the same double)."""
    if isinstance(v, dict):
        return "{" + ", ".join(f"{json.dumps(k)}: {_json(x)}" for k, x in v.items()) + "}"
    if isinstance(v, list):
        return "[" + ", ".join(_json(x) for x in v) + "]"
    if isinstance(v, float):
        r = repr(v)
        if "e" in r and "." not in r:
            m, e = r.split("e")
            r = f"{m}.0e{e}"
        return r
    return json.dumps(v)


def _line(doc: dict[str, Any]) -> str:
    return "--- " + _json(plain(doc)) + "\n"


def read_sweep_file(path: Path) -> tuple[dict[str, Any], list[dict[str, Any]]]:
    """(header, task records) of a results file; a truncated last line is dropped."""
    header: dict[str, Any] | None = None
    records: list[dict[str, Any]] = []
    text = Path(path).read_text()
    lines = text.split("\n")
    complete = lines[:-1] if not text.endswith("\n") else lines  # last one cut short
    for n, line in enumerate(complete, 1):
        if not line.strip() or line.startswith("#"):
            continue
        if not line.startswith("--- {"):
            raise ValueError(f"{path}:{n}: not a sweep document line")
        doc = json.loads(line[4:])
        if header is None:
            if doc.get("format") != FORMAT:
                raise ValueError(f"{path}: format {doc.get('format')!r}, expected {FORMAT!r}")
            header = doc
        else:
            records.append(doc)
    if header is None:
        raise ValueError(f"{path}: no header")
    return header, records


class SweepFile:
    """Append-only writer of one sweep's results, with resume.

    ``open(sweep)`` keeps from an existing file the latest "ok" record of every task
    whose key and digest are still in the sweep (failed tasks run again), rewrites the
    file with the new header and those records, and returns them by key.
    """

    def __init__(self, path: Path) -> None:
        self.path = Path(path)
        self._f: Any = None
        self._header: dict[str, Any] = {}

    def open(self, sweep: Sweep, fresh: bool = False) -> dict[str, dict[str, Any]]:
        kept: dict[str, dict[str, Any]] = {}
        if self.path.exists() and not fresh:
            _, records = read_sweep_file(self.path)
            digests = {t.key: t.digest for t in sweep.tasks}
            for r in records:
                if r["status"] == "ok" and digests.get(r["key"]) == r["digest"]:
                    kept[r["key"]] = r
        self._header = {
            "format": FORMAT, "sweep": sweep.name, "study": sweep.study, "meta": sweep.meta,
            "tasks": [{"key": t.key, "kind": t.kind, "digest": t.digest, "params": t.params,
                       "needs": t.needs} for t in sweep.tasks],
        }
        order = {t.key: i for i, t in enumerate(sweep.tasks)}
        self._rewrite(sorted(kept.values(), key=lambda r: order[r["key"]]))
        self._f = self.path.open("a")
        return kept

    def _rewrite(self, records: list[dict[str, Any]]) -> None:
        self.path.parent.mkdir(parents=True, exist_ok=True)
        tmp = self.path.with_name(self.path.name + ".tmp")
        with tmp.open("w") as f:
            f.write(_COMMENT.format(fmt=FORMAT))
            f.write(_line(self._header))
            for r in records:
                f.write(_line(r))
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, self.path)

    def append(self, record: dict[str, Any]) -> None:
        """One finished task, written whole and flushed (a crash loses at most it)."""
        self._f.write(_line(record))
        self._f.flush()

    def close(self, compact: bool = False) -> None:
        """Close; with ``compact`` rewrite the file in task order (latest record per key)."""
        if self._f is not None:
            self._f.close()
            self._f = None
        if compact:
            _, records = read_sweep_file(self.path)
            latest = {r["key"]: r for r in records}
            order = [t["key"] for t in self._header["tasks"]]
            self._rewrite([latest[k] for k in order if k in latest])
