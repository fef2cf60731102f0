"""The roadside unit: replay the infrastructure sweeps of a root at their times, run LET-VIC's roadside half
(infrastructure pillars + trunk), sign each message and publish it over zenoh.

Example (one machine; the vehicle listens on the default endpoint):
  letvic keys --out keys/
  letvic vehicle --checkpoint M --data ROOT --trust keys/roadside.pub --out results/ &
  letvic roadside --checkpoint M --data ROOT --key keys/roadside.key
Two machines: the vehicle --listen tcp/0.0.0.0:7447, the roadside --connect tcp/VEHICLE:7447, both with the
same --start-at UNIX_TIME; through a zenohd router both --connect tcp/ROUTER:7447 (docs/runtime.md).
The fault flags (--drop, --delay-ms, --reorder, --duplicate) make the link lossy, late, out of order or
duplicating, for tests and demos.
"""

from __future__ import annotations

import argparse


def add_arguments(p: argparse.ArgumentParser) -> None:
    from letvic.arguments import number
    from letvic.runtime.options import add_common_arguments
    from letvic.runtime.roadside import DEFAULT_MAX_LAG_S

    p.formatter_class = argparse.RawDescriptionHelpFormatter
    add_common_arguments(p, listens_by_default=False)
    p.add_argument("--key", required=True, metavar="PRIVATE", help="the unit's private key (letvic keys)")
    p.add_argument("--dtype", choices=("float16", "float32"), default="float16",
                   help="number type of the features sent (default float16: half the bytes)")
    p.add_argument("--max-lag-ms", type=number(float, at_least=0), default=1000 * DEFAULT_MAX_LAG_S,
                   help="skip a sweep already this overdue instead of sending it late (default %(default)g)")
    p.add_argument("--wait-vehicle-s", type=number(float, at_least=0), default=10.0,
                   help="before starting, wait this long for a subscriber (default 10; it then starts anyway)")
    p.add_argument("--status-every", type=number(int, at_least=0), default=0, metavar="N",
                   help="print the status line every N messages (default 0: at the end only)")
    faults = p.add_argument_group("fault injection (tests, demos)")
    faults.add_argument("--drop", type=number(float, at_least=0, at_most=1), default=0.0, help="loss probability")
    faults.add_argument("--delay-ms", type=number(float, at_least=0), default=0.0, help="added delay")
    faults.add_argument("--reorder", type=number(float, at_least=0, at_most=1), default=0.0,
                        help="probability that a message is held 250 ms (later ones overtake it)")
    faults.add_argument("--duplicate", type=number(float, at_least=0, at_most=1), default=0.0,
                        help="probability that a message is sent twice")
    faults.add_argument("--fault-seed", type=int, default=0, help="seed of the fault draws")


def run(args: argparse.Namespace) -> int:
    import sys

    from letvic.engine.distributed import pick_device
    from letvic.engine.trainer import load_model
    from letvic.errors import ConfigError
    from letvic.runtime.faults import FaultPlan, FaultyLink
    from letvic.runtime.keys import load_signing_key
    from letvic.runtime.message import FeatureDtype
    from letvic.runtime.options import check_start_at, endpoints, set_threads, start_time
    from letvic.runtime.replay import ReplayClock, open_replay
    from letvic.runtime.roadside import run_roadside
    from letvic.runtime.transport import Publisher, open_session

    check_start_at(args.start_at)
    set_threads(args.threads)
    key = load_signing_key(args.key)
    model = load_model(args.checkpoint, pick_device(args.device))
    if not model.cfg.use_infrastructure:
        raise ConfigError(f"--checkpoint {args.checkpoint}: a LET-V model (use_infrastructure false) has no "
                          "roadside half")
    dataset, schedule = open_replay(args.data, args.split)
    if not schedule.infrastructure:
        raise ConfigError(f"--data {args.data}: split {args.split!r} has no infrastructure sweep to send")
    plan = FaultPlan(drop=args.drop, delay_s=args.delay_ms / 1000.0, reorder=args.reorder,
                     duplicate=args.duplicate, seed=args.fault_seed)
    session = open_session(endpoints(args, listens_by_default=False))
    try:
        publisher = Publisher(session, args.topic)
        if not publisher.wait_matched(args.wait_vehicle_s):
            print(f"letvic roadside: no vehicle subscribed within {args.wait_vehicle_s:g} s; sending anyway",
                  file=sys.stderr)
        link = FaultyLink(publisher.send, plan)
        clock = ReplayClock(start_time(args.start_at), args.speed)
        every = args.status_every

        def status(report):
            if every and report.sent % every == 0:
                print(f"roadside: {report.status_line()}", file=sys.stderr, flush=True)

        report = run_roadside(model, dataset, schedule, key, link.send, clock, FeatureDtype.parse(args.dtype),
                              args.max_lag_ms / 1000.0, on_sent=status)
        link.close()
    finally:
        session.close()
    faults = f"; link faults: {plan.describe()} (dropped {link.counts.dropped}, reordered {link.counts.reordered}, " \
             f"duplicated {link.counts.duplicated})" if plan.active else ""
    print(f"roadside: {report.status_line()}{faults}", flush=True)
    return 0
