"""The ``isac-cosim`` command line (ARCHITECTURE "Contracts": CLI).

    isac-cosim run SCENARIO.sumocfg [--config X.yaml] [--route-files A,B] [--policy NAME|ckpt:PATH]
                   [--duration S] [--seed N] [--out RUN_DIR] [--set key=value ...] [--record-radio all|served|none]
    isac-cosim radio probe FILE.json
    isac-cosim evaluate --scenario X.sumocfg --policies a,b,c --seeds N [--duration S] --out DIR
    isac-cosim train --scenario X.sumocfg [--config Y.yaml] --steps N --out DIR [--resume] [--device cpu|cuda]
    isac-cosim reproduce [--quick] [--out DIR] [--training DIR] [--evaluation DIR ...]   (the paper's figures and page)
    isac-cosim replay RUN.mcap
    isac-cosim log info|recover|foxglove ...
    isac-cosim config [--config X.yaml]        (print the resolved configuration / key reference)

Errors the user can fix are printed as one line (``isac-cosim: error: ...``) with exit code 2, no traceback.

Each command imports its machinery (runner, recording reader, experiments) when it runs, so that ``--help`` and
argument errors answer in ~0.1 s instead of the ~0.9 s those imports take; the layering itself has no cycle
(``tests/test_layers.py``).
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from pathlib import Path

from isac_cosim.cliargs import Parser as _Parser
from isac_cosim.cliargs import non_negative_int as _seed
from isac_cosim.cliargs import positive_number
from isac_cosim.cliargs import split_csv as _split_csv
from isac_cosim.errors import NumericalError, UserError
from isac_cosim.experiments.cli import add_commands as add_experiment_commands
from isac_cosim.experiments.reproduce import add_commands as add_reproduce_command
from isac_cosim.recording.cli import add_commands as add_recording_commands
from isac_cosim.threads import pin_threads

EPILOG = """examples:
  isac-cosim run sumo_scenarios/urban_4lane/urban_4lane.sumocfg --config sumo_scenarios/urban_4lane/paper.yaml
  isac-cosim run my.sumocfg --route-files rush_hour.rou.xml --duration 60 --seed 3 --policy voi
  isac-cosim run my.sumocfg --set radio.n_resource_units=256 --set voi.threshold_bits=0.1
  isac-cosim radio probe tests/radio/data/probe_two_rsu.json
"""


_positive_float = positive_number("seconds")


def build_parser() -> argparse.ArgumentParser:
    """The ``isac-cosim`` argument parser: ``run``, ``radio``, ``config`` and the subcommands the recording,
    experiments (``evaluate``, ``sweep``, ``figures``, ``reproduce``) and training packages register."""
    p = _Parser(prog="isac-cosim", description="Co-simulation of SUMO traffic, cell-free ISAC radio and "
                "multi-agent RL for safety-aware V2X.", epilog=EPILOG,
                formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = p.add_subparsers(dest="command", required=True, parser_class=_Parser)

    run = sub.add_parser("run", help="run the co-simulation on a SUMO scenario and write a run directory",
                         description="Run SUMO + radio + policy on SCENARIO.sumocfg. Writes RUN_DIR/config.yaml, "
                         "manifest.json, metrics.json and run.mcap, shows a progress bar and ends with a summary.",
                         epilog=EPILOG, formatter_class=argparse.RawDescriptionHelpFormatter)
    run.add_argument("scenario", help="a SUMO .sumocfg (any valid one: RSUs and CAV marks are added if missing)")
    run.add_argument("--config", help="YAML file with configuration sections (see `isac-cosim config --keys`)")
    run.add_argument("--route-files", help="comma-separated demand files that replace the .sumocfg's")
    run.add_argument("--policy", help="none, nearest, voi, all, ... or ckpt:PATH (default: agents.policy)")
    run.add_argument("--duration", type=_positive_float, help="simulated seconds after warm-up "
                     "(default: time.duration_s, else until the .sumocfg end)")
    run.add_argument("--seed", type=_seed, help="seed of SUMO and every random draw (default: seed in config, 0)")
    run.add_argument("--out", help="run directory (default: runs/<scenario>-<policy>-seed<N>-<time>)")
    run.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                     help="override a config key, e.g. --set radio.n_antennas=16 (repeatable)")
    run.add_argument("--record-radio", choices=("all", "served", "none"), help="radio streams in the log "
                     "(default: recording.radio, 'served')")
    run.add_argument("--record-decimation", type=int, metavar="N", help="log the radio streams of every N-th "
                     "short-term slot (default: recording.radio_decimation)")
    run.add_argument("--no-record", action="store_true", help="do not write run.mcap")
    run.add_argument("--quiet", action="store_true", help="no progress bar")

    radio = sub.add_parser("radio", help="radio-layer tools")
    rsub = radio.add_subparsers(dest="radio_command", required=True, parser_class=_Parser)
    probe = rsub.add_parser("probe", help="evaluate one short-term slot from an explicit JSON snapshot "
                            "(MODEL 11) and print JSON")
    probe.add_argument("file", help="probe input JSON (keys: config, rsu_pos, rsu_axis, veh_pos, veh_vel, role, "
                       "clusters, rho)")

    cfg = sub.add_parser("config", help="print the resolved configuration, or the reference of every key")
    cfg.add_argument("--config", help="YAML file to resolve")
    cfg.add_argument("--set", action="append", default=[], metavar="KEY=VALUE")
    cfg.add_argument("--keys", action="store_true", help="list every key with its default and meaning")

    add_recording_commands(sub, _Parser)
    add_experiment_commands(sub, _Parser)
    add_reproduce_command(sub, _Parser)
    _add_agent_commands(sub)
    return p


def _add_agent_commands(sub) -> None:
    """``train`` from the ``agents`` package (ARCHITECTURE: ``isac_cosim`` imports ``agents`` only inside functions;
    ``agents.training.cli`` imports nothing heavy until the command runs)."""
    from agents.training.cli import add_commands as add_training

    add_training(sub, _Parser)


def _cmd_run(args: argparse.Namespace) -> int:
    from isac_cosim import runner
    from isac_cosim.config import load_config

    overrides = list(args.set)
    if args.seed is not None:
        overrides.append(f"seed={args.seed}")
    if args.record_radio:
        overrides.append(f"recording.radio={args.record_radio}")
    if args.record_decimation is not None:
        overrides.append(f"recording.radio_decimation={args.record_decimation}")
    config = load_config(args.config, overrides)
    run = runner.prepare(args.scenario, config, _split_csv(args.route_files), args.policy, args.duration)
    from agents.policy import make_policy

    make_policy(run.policy_name, config)
    out = Path(args.out) if args.out else runner.default_out_dir(run)
    from isac_cosim.report import RunConsole

    console = RunConsole(quiet=args.quiet)
    console.header(run, out)
    with console.progress(run.duration_s) as advance:
        try:
            metrics = runner.execute(run, out, record=False if args.no_record else None, on_progress=advance)
        except KeyboardInterrupt:
            console.interrupted(out)
            return 130
    console.summary(metrics, out)
    return 0


def _cmd_radio(args: argparse.Namespace) -> int:
    from isac_cosim.radio.probe import main as probe_main

    return probe_main([args.file])


def _cmd_config(args: argparse.Namespace) -> int:
    import yaml

    from isac_cosim.config import describe, load_config, to_dict

    if args.keys:
        for key, default, help_text in describe():
            print(f"{key:40s} {default:>14s}  {help_text}")
        return 0
    print(yaml.safe_dump(to_dict(load_config(args.config, args.set)), sort_keys=False, allow_unicode=True), end="")
    return 0


COMMANDS = {"run": _cmd_run, "radio": _cmd_radio, "config": _cmd_config}


def main(argv: Sequence[str] | None = None) -> int:
    """The ``isac-cosim`` entry point: parse ``argv`` (None: ``sys.argv``) and run the command. Returns the exit
    code: 0 done, 1 some runs failed, 2 a user error (one line on stderr), 130 interrupted."""
    pin_threads()
    parser = build_parser()
    args = parser.parse_args(argv)
    handler = COMMANDS.get(args.command) or getattr(args, "handler", None)
    if handler is None:
        raise RuntimeError(f"command {args.command!r} has no handler")
    try:
        return int(handler(args) or 0)
    except (UserError, NumericalError) as exc:
        print(f"isac-cosim: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("isac-cosim: interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:
        return 0


if __name__ == "__main__":
    sys.exit(main())
