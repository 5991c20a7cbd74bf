#!/usr/bin/env python3
"""Independent check of a run's MCAP trace, with the official Python reader.

Usage: python .ci/check_trace.py TRACE.mcap SUMMARY.json

Needs the PyPI packages `mcap` and `jsonschema` (Python 3.11). Checks that:
  - the trace is a complete MCAP file (summary section present, chunk CRCs valid);
  - every channel has a `jsonschema` schema whose JSON Schema is an object schema, and
    `json` messages;
  - every message is standard JSON (no NaN/Infinity) and validates against its channel's
    schema (Foxglove's included);
  - log_time never decreases within a channel, in file order;
  - the message counts agree with the MCAP statistics and with SUMMARY.json:
    /uplink/measurement == uplink_publishes, /downlink/command == downlink_publishes,
    their sum == wireless_accesses, /controller/output == updates, unaccounted_publishes == 0.
Prints a report per channel, then each check; exits 1 if any check fails (2 on bad usage).
"""

from __future__ import annotations

import json
import sys
from dataclasses import dataclass, field
from typing import Any

import jsonschema
from jsonschema.validators import validator_for
from mcap.reader import NonSeekingReader, make_reader

MAX_ERRORS_SHOWN = 3

UPLINK = "/uplink/measurement"
DOWNLINK = "/downlink/command"
CONTROLLER = "/controller/output"


def reject_constant(name: str) -> Any:
    raise ValueError(f"non-standard JSON constant {name}")


def strict_json(data: bytes | str) -> Any:
    return json.loads(data, parse_constant=reject_constant)


@dataclass
class ChannelReport:
    topic: str
    schema_name: str = ""
    count: int = 0
    first_log_time: int | None = None
    last_log_time: int | None = None
    invalid: int = 0
    decreasing: int = 0
    errors: list[str] = field(default_factory=list)
    validator: Any = None
    setup_ok: bool = True

    def error(self, text: str) -> None:
        if len(self.errors) < MAX_ERRORS_SHOWN:
            self.errors.append(text)


class Checker:
    def __init__(self) -> None:
        self.results: list[tuple[bool, str]] = []

    def check(self, ok: bool, text: str) -> bool:
        self.results.append((bool(ok), text))
        return bool(ok)

    @property
    def failed(self) -> bool:
        return any(not ok for ok, _ in self.results)


def setup_channel(report: ChannelReport, schema: Any, channel: Any) -> None:
    """Checks a channel's encodings and schema, and prepares its validator."""
    problems = []
    if channel.message_encoding != "json":
        problems.append(f"message encoding {channel.message_encoding!r}, not 'json'")
    if schema is None:
        problems.append("no schema")
    else:
        report.schema_name = schema.name
        if schema.encoding != "jsonschema":
            problems.append(f"schema encoding {schema.encoding!r}, not 'jsonschema'")
        else:
            try:
                document = strict_json(schema.data)
                if not isinstance(document, dict) or document.get("type") != "object":
                    problems.append('the JSON Schema is not {"type": "object", ...}')
                cls = validator_for(document, default=jsonschema.Draft202012Validator)
                cls.check_schema(document)
                report.validator = cls(document)
            except (ValueError, jsonschema.exceptions.SchemaError) as e:
                problems.append(f"schema is not a valid JSON Schema: {e}")
    for p in problems:
        report.error(p)
    report.setup_ok = not problems


def read_messages(path: str, reports: dict[int, ChannelReport], checker: Checker) -> Any:
    """Reads every message in file order; returns the MCAP summary (None if missing)."""
    with open(path, "rb") as f:
        reader = make_reader(f, validate_crcs=True)
        summary = None
        try:
            summary = reader.get_summary()
        except Exception as e:  # a truncated file has no footer
            checker.check(False, f"the trace is a complete MCAP file (footer/summary readable): {e}")
        else:
            checker.check(summary is not None, "the trace has a summary section")
        if summary is None:
            f.seek(0)
            reader = NonSeekingReader(f, validate_crcs=True)
        try:
            for schema, channel, message in reader.iter_messages(log_time_order=False):
                report = reports.get(channel.id)
                if report is None:
                    report = reports[channel.id] = ChannelReport(channel.topic)
                    setup_channel(report, schema, channel)
                report.count += 1
                t = message.log_time
                if report.last_log_time is not None and t < report.last_log_time:
                    report.decreasing += 1
                    report.error(f"log_time {t} after {report.last_log_time} (sequence {message.sequence})")
                if report.first_log_time is None:
                    report.first_log_time = t
                report.last_log_time = t if report.last_log_time is None else max(t, report.last_log_time)
                if not report.setup_ok:
                    continue
                try:
                    payload = strict_json(message.data)
                except ValueError as e:
                    report.invalid += 1
                    report.error(f"sequence {message.sequence}: not JSON: {e}")
                    continue
                error = jsonschema.exceptions.best_match(report.validator.iter_errors(payload))
                if error is not None:
                    report.invalid += 1
                    where = "/".join(str(p) for p in error.absolute_path) or "(root)"
                    report.error(f"sequence {message.sequence}: {where}: {error.message}")
        except Exception as e:
            checker.check(False, f"every message is readable (reading stopped: {type(e).__name__}: {e})")
    return summary


def main(argv: list[str]) -> int:
    if len(argv) != 3:
        print(__doc__.strip().splitlines()[2], file=sys.stderr)
        return 2
    trace_path, summary_path = argv[1], argv[2]
    checker = Checker()
    try:
        with open(summary_path, encoding="utf-8") as f:
            run_summary = strict_json(f.read())
    except (OSError, ValueError) as e:
        print(f"cannot read {summary_path}: {e}", file=sys.stderr)
        return 2
    if not isinstance(run_summary, dict):
        print(f"{summary_path} is not a JSON object", file=sys.stderr)
        return 2

    try:
        with open(trace_path, "rb") as f:
            magic = f.read(8)
    except OSError as e:
        print(f"cannot read {trace_path}: {e}", file=sys.stderr)
        return 1
    if magic != b"\x89MCAP0\r\n":
        print(f"{trace_path} is not an MCAP file (it does not start with the MCAP magic)", file=sys.stderr)
        return 1

    reports: dict[int, ChannelReport] = {}
    try:
        mcap_summary = read_messages(trace_path, reports, checker)
    except Exception as e:
        print(f"cannot open {trace_path} as MCAP: {type(e).__name__}: {e}", file=sys.stderr)
        return 1

    print(f"trace {trace_path}")
    for channel_id, r in sorted(reports.items(), key=lambda kv: kv[1].topic):
        times = f"log_time {r.first_log_time}..{r.last_log_time}" if r.count else "no messages"
        print(f"  {r.topic:<24} {r.schema_name:<22} {r.count:>8} msgs  {times}  invalid {r.invalid}")
        for e in r.errors:
            print(f"      ! {e}")
        checker.check(
            r.setup_ok and r.invalid == 0 and r.decreasing == 0,
            f"{r.topic}: "
            + (
                f"jsonschema/json channel, {r.count - r.invalid} of {r.count} messages valid, "
                if r.setup_ok
                else f"channel not jsonschema/json (its {r.count} messages not validated), "
            )
            + f"{r.decreasing} log_time decreases",
        )

    counts: dict[str, int] = {}
    for r in reports.values():
        counts[r.topic] = counts.get(r.topic, 0) + r.count
    if mcap_summary is not None and mcap_summary.statistics is not None:
        expected = mcap_summary.statistics.channel_message_counts
        read = {cid: r.count for cid, r in reports.items()}
        checker.check(
            {k: v for k, v in expected.items() if v} == {k: v for k, v in read.items() if v},
            f"message counts match the MCAP statistics ({mcap_summary.statistics.message_count} messages)",
        )

    def against(topic_count: int, key: str, what: str) -> None:
        if key not in run_summary:
            checker.check(False, f"{summary_path} has {key!r}")
            return
        value = run_summary[key]
        checker.check(topic_count == value, f"{what} ({topic_count}) == summary[{key!r}] ({value})")

    uplink, downlink, updates = counts.get(UPLINK, 0), counts.get(DOWNLINK, 0), counts.get(CONTROLLER, 0)
    against(uplink, "uplink_publishes", f"{UPLINK} messages")
    against(downlink, "downlink_publishes", f"{DOWNLINK} messages")
    against(uplink + downlink, "wireless_accesses", "uplink + downlink messages")
    against(updates, "updates", f"{CONTROLLER} messages")
    if "unaccounted_publishes" in run_summary:
        value = run_summary["unaccounted_publishes"]
        checker.check(value == 0, f"summary['unaccounted_publishes'] == 0 ({value})")
    else:
        checker.check(False, f"{summary_path} has 'unaccounted_publishes'")

    print("checks")
    for ok, text in checker.results:
        print(f"  {'PASS' if ok else 'FAIL'}  {text}")
    failures = sum(1 for ok, _ in checker.results if not ok)
    print(f"{len(checker.results) - failures} passed, {failures} failed")
    return 1 if checker.failed else 0


if __name__ == "__main__":
    sys.exit(main(sys.argv))
