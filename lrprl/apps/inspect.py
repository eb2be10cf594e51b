"""``lrprl-inspect FILE.mcap``: summarise, print, export or recover an lrprl MCAP log.

lrprl-inspect run.mcap                   # channels, counts, time span, last value of each metric
lrprl-inspect run.mcap --topic /eval     # that topic's messages as JSON lines
lrprl-inspect run.mcap --csv eval.csv --topic /eval   # CSV export (all topics without --topic)
lrprl-inspect run.mcap --recover fixed.mcap           # a finished copy of a truncated log
lrprl-inspect run.mcap --config          # the resolved config stored in the log
"""

from __future__ import annotations

import argparse
import csv
import json
import os
import sys
from collections import Counter

from lrprl.runs.mcap_log import read_log, write_log


def summary(path: str) -> str:
    log = read_log(path)
    lines = [f"{path}: {'complete' if log.complete else 'TRUNCATED/CORRUPT'}"]
    if log.error:
        lines.append(f"  problem: {log.error}; {len(log.messages)} messages recovered")
    if log.messages:
        times = [t for _, t, _ in log.messages]
        lines.append(f"  time span: {(max(times) - min(times)) / 1e9:.1f} s, {len(log.messages)} messages")
    counts = Counter(t for t, _, _ in log.messages)
    last: dict[str, dict] = {}
    for topic, _, message in log.messages:
        last.setdefault(topic, {}).update(message)
    for topic in sorted(counts):
        values = ", ".join(f"{k}={_fmt(v)}" for k, v in last[topic].items())
        lines.append(f"  {topic:<10} {counts[topic]:>7} msgs   last: {values}")
    if log.metadata:
        lines.append(f"  metadata: {', '.join(sorted(log.metadata))}")
    return "\n".join(lines)


def _fmt(v):
    return f"{v:.4g}" if isinstance(v, float) else str(v)


def _write_csv(path: str, messages) -> None:
    """One row per message: topic, log time, then every field any message has."""
    fields = sorted({k for _, _, m in messages for k in m})
    with open(path, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["topic", "log_time_ns", *fields])
        for topic, t, m in messages:
            w.writerow(
                [
                    topic,
                    t,
                    *(json.dumps(m[k]) if isinstance(m.get(k), list) else m.get(k, "") for k in fields),
                ]
            )


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="lrprl-inspect", description=__doc__.splitlines()[0])
    parser.add_argument("file")
    parser.add_argument("--topic", help="only this topic (e.g. /eval)")
    parser.add_argument(
        "--csv", metavar="OUT", help="write messages as CSV (columns: topic, log_time_ns, fields)"
    )
    parser.add_argument(
        "--recover", metavar="OUT", help="write a finished MCAP with every recoverable message"
    )
    parser.add_argument("--config", action="store_true", help="print the resolved config stored in the log")
    args = parser.parse_args(argv)
    try:
        log = read_log(args.file)
    except OSError as e:
        print(f"lrprl-inspect: {e}", file=sys.stderr)
        return 2
    messages = [m for m in log.messages if args.topic is None or m[0] == args.topic]
    if args.topic is not None and not messages:
        topics = sorted({t for t, _, _ in log.messages})
        print(f"lrprl-inspect: no messages on {args.topic!r}; topics: {', '.join(topics)}", file=sys.stderr)
        return 2
    if args.recover:
        write_log(args.recover, log).close()
        print(
            f"recovered {len(log.messages)} messages into {args.recover}"
            + (f" ({log.error})" if log.error else "")
        )
    elif args.csv:
        if not os.path.isdir(os.path.dirname(args.csv) or "."):
            print(
                f"lrprl-inspect: --csv {args.csv}: no such directory {os.path.dirname(args.csv)}",
                file=sys.stderr,
            )
            return 2
        _write_csv(args.csv, messages)
        print(f"wrote {len(messages)} messages to {args.csv}")
    elif args.config:
        print(json.dumps(log.config, indent=2))
    elif args.topic:
        for _, t, m in messages:
            print(json.dumps({"log_time_ns": t, **m}))
    else:
        print(summary(args.file))
    return 0 if log.complete or args.recover else 1


if __name__ == "__main__":
    sys.exit(main())
