#!/usr/bin/env python3
"""CPU cost of recording one message: Recording.receive + BagWriter.write.

    source scripts/env.sh && python scripts/bench_bag_write.py [--samples N] [--repeat R]

The message mix is the graph's: real CDR of every project type from nctf_bringup.bag.synthetic
(four per-sample topics at 5 kHz, /clock, markers, ...), fed in log-time order to
``nctf_bringup.bag.recording.Recording.receive`` as the recorder node does. Time is
``time.process_time`` (CPU of this process, all threads; less affected by other load
than wall time) over the receive loop (chunks closed and compressed on the way are
in it), best of ``--repeat`` runs; ``close`` (last chunk, summary, two YAML dumps of the
rosbag2 metadata: once per bag, not per message) is printed apart in ms.
MB/s is payload (CDR) bytes per CPU second, 1 MB = 10^6 bytes.

Baseline in the same run: the ``mcap`` package's writer (mcap.writer.Writer, as the
bag writer used it until 2026-12: chunked, all indexes, statistics, summary offsets)
fed the same messages through ``add_message`` with the stamp read from the CDR bytes,
which is what the old BagWriter.write did per message (a lower bound of its cost).
The last line is ``bench_bag_write: N messages, X.XX us per message (CPU), Y MB/s`` for
the project's writer with zstd (the recorder's default).
"""

from __future__ import annotations

import argparse
import gc
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any


def messages(samples: int, tmp: Path) -> tuple[dict[str, tuple[str, bool]],
                                               list[tuple[str, bytes]]]:
    """({topic: (type, sim_stamped)}, [(topic, cdr)] in log-time order)."""
    from nctf_bringup.bag.reader import BagReader
    from nctf_bringup.bag.recording import DEFAULT_TOPICS
    from nctf_bringup.bag.synthetic import write_step_bag

    src = tmp / "src"
    write_step_bag(src, n=samples)
    bag = BagReader(src)
    topics = {n: (t.type, DEFAULT_TOPICS[n].sim_stamped) for n, t in bag.topics.items()}
    return topics, [(m.topic, m.data) for m in bag.messages()]


def best(run: Callable[[int], Any], repeat: int) -> Any:
    """Smallest result of ``repeat`` runs (GC off inside each, as it is cheap
    here and its pauses are not the writer's cost)."""
    out = []
    for k in range(repeat):
        gc.collect()
        gc.disable()
        try:
            out.append(run(k))
        finally:
            gc.enable()
    return min(out)


def bench_recording(topics: dict[str, tuple[str, bool]], msgs: list[tuple[str, bytes]],
                    compression: str, tmp: Path, repeat: int) -> tuple[float, float]:
    """(CPU s of the receive loop, CPU s of close)."""
    from nctf_bringup.bag.metadata import qos_profile
    from nctf_bringup.bag.recording import Recording

    table = {n: (typ, [qos_profile()], stamped) for n, (typ, stamped) in topics.items()}

    def run(k: int) -> float:
        rec = Recording(tmp / f"rec_{compression}_{k}", table, compression=compression)
        receive = rec.receive
        t0 = time.process_time()
        for topic, data in msgs:
            receive(topic, data)
        t1 = time.process_time()
        rec.close()
        return t1 - t0, time.process_time() - t1

    return best(run, repeat)


def bench_mcap_package(topics: dict[str, tuple[str, bool]],
                       msgs: list[tuple[str, bytes]], compression: str, tmp: Path,
                       repeat: int) -> float | None:
    """CPU s of mcap.writer.Writer.add_message for every message (None if mcap is not
    installed)."""
    try:
        from mcap.writer import CompressionType, IndexType, Writer
    except ImportError:
        return None
    from nctf_bringup.bag.writer import cdr_stamp_ns

    kind = {"zstd": CompressionType.ZSTD, "lz4": CompressionType.LZ4,
            "none": CompressionType.NONE}[compression]

    def run(k: int) -> float:
        with open(tmp / f"mcap_{compression}_{k}.mcap", "wb") as fh:
            w = Writer(fh, chunk_size=1 << 20, compression=kind, index_types=IndexType.ALL,
                       use_chunking=True, use_statistics=True, use_summary_offsets=True)
            w.start(profile="ros2", library="bench")
            sid = w.register_schema(name="x", encoding="ros2msg", data=b"")
            ids = {n: w.register_channel(topic=n, message_encoding="cdr", schema_id=sid)
                   for n in topics}
            seq = dict.fromkeys(topics, 0)
            t0 = time.process_time()
            for topic, data in msgs:
                t = cdr_stamp_ns(data)
                w.add_message(ids[topic], t, data, t, seq[topic])
                seq[topic] += 1
            dt = time.process_time() - t0
            w.finish()
            return dt

    return best(run, repeat)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--samples", type=int, default=25000, help="stage samples (5 kHz)")
    ap.add_argument("--repeat", type=int, default=3, help="runs per case; best is kept")
    ap.add_argument("--no-baseline", action="store_true",
                    help="skip the mcap package's writer")
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as d:
        tmp = Path(d)
        topics, msgs = messages(args.samples, tmp)
        n = len(msgs)
        payload = sum(len(m) for _t, m in msgs)
        print(f"{n} messages ({args.samples} stage samples), {payload / n:.0f} B mean "
              f"payload; CPU time, best of {args.repeat}")
        line = ""
        for comp in ("zstd", "lz4", "none"):
            if not args.no_baseline:
                base = bench_mcap_package(topics, msgs, comp, tmp, args.repeat)
                if base is not None:
                    print(f"  mcap {comp:>4}: mcap.writer.Writer.add_message "
                          f"{base / n * 1e6:6.2f} us per message")
            dt, close = bench_recording(topics, msgs, comp, tmp, args.repeat)
            print(f"  bag  {comp:>4}: Recording.receive + BagWriter.write "
                  f"{dt / n * 1e6:6.2f} us per message, {payload / dt / 1e6:6.1f} MB/s; "
                  f"close {close * 1e3:.1f} ms")
            if comp == "zstd":
                line = (f"bench_bag_write: {n} messages, {dt / n * 1e6:.2f} us per message "
                        f"(CPU), {payload / dt / 1e6:.2f} MB/s")
        print(line)
    return 0


if __name__ == "__main__":
    sys.exit(main())
