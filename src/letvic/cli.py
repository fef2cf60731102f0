"""The ``letvic`` command line: one subcommand per user task, each a thin call into the library.

Each subcommand lives in ``letvic/commands/<name>.py`` with two functions: ``add_arguments(parser)``
and ``run(args) -> int``. Command modules import heavy dependencies (torch, the devkit) inside
``run`` so that ``letvic --help`` and light commands start fast.
"""

from __future__ import annotations

import argparse
import errno
import importlib
import sys

#: subcommand -> (module, one-line help). The table is the whole list: no discovery, no registry.
COMMANDS: dict[str, tuple[str, str]] = {
    "inspect": ("letvic.commands.inspect", "summarise a V2X-Seq-SPD root and sanity-check its calibration"),
    "model-info": ("letvic.commands.model_info", "parameters per module and MACs per frame of a model preset"),
    "simulate": ("letvic.commands.simulate", "simulate a cooperative LiDAR dataset and write it as V2X-Seq-SPD"),
    "show": ("letvic.commands.show", "draw a bird's-eye view of one cooperative frame to a PNG"),
    "evaluate": ("letvic.commands.evaluate", "nuScenes-protocol detection and tracking metrics of a results file"),
    "train": ("letvic.commands.train", "train LET-VIC / LET-V on an SPD root (single process or torchrun)"),
    "track": ("letvic.commands.track", "track an SPD split with a checkpoint and write results files"),
    "baseline": ("letvic.commands.baseline", "PointPillars (or LET-VIC detections) + AB3DMOT over an SPD split; "
                 "writes results files"),
    "demo": ("letvic.commands.demo", "simulate, track with the shipped LET-VIC and LET-V, evaluate, draw"),
    "record": ("letvic.commands.record", "record a run in 3-D over time for Rerun (.rrd) or Foxglove (.mcap)"),
    "benchmark": ("letvic.commands.benchmark", "the paper's tables (latency, CEC, sparse), cost and visuals, cached"),
    "keys": ("letvic.commands.keys", "make an Ed25519 key pair for a roadside unit (signs its messages)"),
    "roadside": ("letvic.commands.roadside", "roadside unit: replay infrastructure sweeps, send signed features "
                 "over zenoh"),
    "vehicle": ("letvic.commands.vehicle", "vehicle: replay vehicle sweeps, fuse received features, track, write "
                "results"),
    "cooperate": ("letvic.commands.cooperate", "run roadside and vehicle as two processes on this machine (demo)"),
}


#: OSError numbers that mean the environment refused (not a letvic bug): printed as one line, exit 1
_ENVIRONMENT_ERRNOS = frozenset({errno.ENOSPC, errno.EDQUOT, errno.EROFS, errno.EACCES, errno.EPERM})


def build_parser() -> argparse.ArgumentParser:
    from letvic import __version__

    parser = argparse.ArgumentParser(prog="letvic", description="LET-VIC cooperative LiDAR detection and tracking")
    parser.add_argument("--version", action="version", version=f"letvic {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name, (module_name, help_text) in COMMANDS.items():
        module = importlib.import_module(module_name)
        p = sub.add_parser(name, help=help_text, description=(module.__doc__ or help_text).strip())
        module.add_arguments(p)
        p.set_defaults(_run=module.run)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if not getattr(args, "command", None):
        parser.print_help()
        return 2
    from letvic.errors import LetvicError, one_line

    try:
        return int(args._run(args) or 0)
    except LetvicError as exc:
        print(f"letvic {args.command}: error: {one_line(str(exc))}", file=sys.stderr)
        return 1
    except OSError as exc:
        # the environment refused a write (full disk, quota, read-only or forbidden path): one line naming
        # the file; any other OSError is unexpected and keeps its traceback
        if exc.errno not in _ENVIRONMENT_ERRNOS:
            raise
        where = exc.filename if exc.filename is not None else "(unknown file)"
        print(f"letvic {args.command}: error: {one_line(f'{where}: {exc.strerror or exc}')}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print(f"letvic {args.command}: interrupted", file=sys.stderr)
        return 130
