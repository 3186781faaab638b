"""``isac-cosim replay`` and ``isac-cosim log info|recover|foxglove`` (registered by ``isac_cosim.cli``).

    isac-cosim replay RUN [--json]                      RUN = run directory, run.mcap, run-0001.mcap or a .part
    isac-cosim log info FILE [--json]
    isac-cosim log recover FILE.part -o OUT.mcap [--force]
    isac-cosim log foxglove RUN -o VIEW.mcap [--rate HZ] [--force]

Bad input (missing file, not MCAP, an MCAP file from another tool, an output that would overwrite the input)
raises :class:`~isac_cosim.recording.reader.LogError`: one line, exit code 2. A log read by scanning (a
crashed run's ``.part``) gives a warning line on stderr.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from isac_cosim.cliargs import positive_number
from isac_cosim.errors import UserError

REPLAY_EPILOG = """examples:
  isac-cosim replay runs/tiny-nearest-seed0-20260101-120000
  isac-cosim replay run.mcap --json > metrics.json
"""
LOG_EPILOG = """examples:
  isac-cosim log info RUN_DIR/run.mcap
  isac-cosim log recover RUN_DIR/run.mcap.part -o RUN_DIR/run.mcap
  isac-cosim log foxglove RUN_DIR/run.mcap -o RUN_DIR/view.mcap --rate 5
"""


_rate = positive_number("frames per second")


def add_commands(subparsers, parser_class) -> None:
    """Register ``replay`` and ``log`` on the top-level subparsers of ``isac-cosim``."""
    fmt = argparse.RawDescriptionHelpFormatter
    rp = subparsers.add_parser(
        "replay", help="recompute and print the run summary from a log alone",
        description="Recompute the run summary from RUN's log (no simulation; radio channels are not needed) "
        "and print the same table as `isac-cosim run`. RUN is a run directory, run.mcap, the first segment "
        "run-0001.mcap, or a crashed run's .part file (read by scanning).", epilog=REPLAY_EPILOG,
        formatter_class=fmt)
    rp.add_argument("log", metavar="RUN", help="run directory or .mcap file")
    rp.add_argument("--json", action="store_true", help="print the summary as JSON instead of a table")
    rp.set_defaults(handler=cmd_replay)

    lg = subparsers.add_parser("log", help="inspect, recover and convert MCAP logs",
                               description="Log tools (the mcap CLI is not needed).", epilog=LOG_EPILOG,
                               formatter_class=fmt)
    sub = lg.add_subparsers(dest="log_command", required=True, parser_class=parser_class)
    info = sub.add_parser("info", help="channels, message counts, time range, and whether the file is complete")
    info.add_argument("file", metavar="FILE", help="run directory, .mcap or .part file")
    info.add_argument("--json", action="store_true", help="machine-readable output")
    info.set_defaults(handler=cmd_info)

    rec = sub.add_parser("recover", help="rewrite a valid, indexed file from a truncated one",
                         description="Read FILE (e.g. a crashed run's run.mcap.part) up to its last complete chunk "
                         "and write every message, metadata record and attachment to a valid, indexed OUT.mcap. "
                         "The input is never modified.")
    rec.add_argument("file", metavar="FILE.part")
    rec.add_argument("-o", "--output", required=True, metavar="OUT.mcap")
    rec.add_argument("--force", action="store_true", help="replace OUT.mcap if it exists")
    rec.set_defaults(handler=cmd_recover)

    fox = sub.add_parser("foxglove", help="write a Foxglove/Lichtblick view (3D scene, plots) of a run",
                         description="Convert RUN's log into VIEW.mcap with Foxglove scene messages: vehicles as "
                         "boxes (CAV blue, HDV grey) with headings, RSUs as labelled masts, beams coloured by SINR, "
                         "a static world→map transform, and flat /metrics for the Plot panel.")
    fox.add_argument("file", metavar="RUN", help="run directory or .mcap file")
    fox.add_argument("-o", "--output", required=True, metavar="VIEW.mcap")
    fox.add_argument("--rate", type=_rate, default=10.0, metavar="HZ", help="scene frames per second (default 10)")
    fox.add_argument("--force", action="store_true", help="replace VIEW.mcap if it exists")
    fox.set_defaults(handler=cmd_foxglove)


def _warn(log) -> None:
    for w in log.warnings:
        print(f"isac-cosim: warning: {w}", file=sys.stderr)


def _guard(fn):
    """Turn read errors of a corrupt file (mcap, protobuf, JSON) into one-line user errors."""

    def run(args: argparse.Namespace) -> int:
        from google.protobuf.message import DecodeError
        from mcap.exceptions import McapError

        try:
            return fn(args)
        except (UserError, BrokenPipeError):
            raise
        except (McapError, DecodeError, ValueError, OSError) as exc:
            name = getattr(args, "log", None) or getattr(args, "file", "")
            raise UserError(f"{name}: cannot read the log ({type(exc).__name__}: {exc})".splitlines()[0]) from None

    run.__name__ = fn.__name__
    return run


@_guard
def cmd_replay(args: argparse.Namespace) -> int:
    """``isac-cosim replay RUN``: recompute the run summary from the log alone and print it (a table, or JSON
    with ``--json``). Returns 0."""
    from isac_cosim.recording.reader import RunLog
    from isac_cosim.recording.replay import summarize

    log = RunLog(args.log)
    _warn(log)
    metrics = summarize(log)
    if args.json:
        from isac_cosim.jsonio import json_text

        print(json.dumps(json.loads(json_text(metrics)), indent=2))
        return 0
    from rich.console import Console

    from isac_cosim.report import summary_table

    title = "replayed run summary" + ("" if log.complete else " (incomplete log)")
    Console().print(summary_table(metrics, title=title))
    return 0


@_guard
def cmd_info(args: argparse.Namespace) -> int:
    """``isac-cosim log info FILE``: print what a log holds (files, time range, channels; JSON with ``--json``);
    warnings go to stderr. Returns 0."""
    from isac_cosim.recording.tools import format_info, info

    d = info(args.file)
    for w in d["warnings"]:
        print(f"isac-cosim: warning: {w}", file=sys.stderr)
    print(json.dumps(d, indent=2) if args.json else format_info(d))
    return 0


@_guard
def cmd_recover(args: argparse.Namespace) -> int:
    """``isac-cosim log recover FILE -o OUT``: rewrite every readable record of a torn log as a valid file and
    say what was kept. Returns 0."""
    from isac_cosim.recording.tools import recover

    r = recover(args.file, args.output, force=args.force)
    span = "no messages" if r.start_s is None else f"{r.start_s:.3f} … {r.end_s:.3f} s"
    how = "the input was complete" if r.source_complete else (
        f"kept bytes 0…{r.scanned_bytes} of {r.source_bytes}" + (f", then: {r.stopped}" if r.stopped else ""))
    print(f"recovered {r.messages} messages on {r.channels} channels ({span}) into {args.output}; {how}")
    return 0


@_guard
def cmd_foxglove(args: argparse.Namespace) -> int:
    """``isac-cosim log foxglove RUN -o OUT``: write a Foxglove view of the run (scene frames at ``--rate`` Hz)
    and print the messages written per topic. Returns 0."""
    from isac_cosim.recording.foxglove import to_foxglove
    from isac_cosim.recording.reader import RunLog, log_files
    from isac_cosim.recording.tools import check_output

    out = Path(args.output)
    check_output(out, log_files(args.file), args.force)
    _warn(RunLog(args.file))
    counts = to_foxglove(args.file, out, rate_hz=args.rate)
    print(f"wrote {out}: " + ", ".join(f"{t} {n}" for t, n in counts.items()))
    return 0
