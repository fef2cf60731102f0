"""Both programs' loops in one process, over zenoh on loopback (127.0.0.1, a free port, no scouting): the harness
of the fault tests."""

from __future__ import annotations

import threading
import time
from dataclasses import dataclass, field

from letvic.data.formats import open_dataset
from letvic.runtime.faults import FaultPlan, FaultyLink
from letvic.runtime.figures import RoadsideReport, VehicleReport
from letvic.runtime.guard import GuardConfig, MessageGuard
from letvic.runtime.keys import SigningKey
from letvic.runtime.launch import free_loopback_port as free_port
from letvic.runtime.message import model_id
from letvic.runtime.replay import ReplayClock, ReplaySchedule
from letvic.runtime.roadside import run_roadside
from letvic.runtime.split import roadside_shapes
from letvic.runtime.tracker import VehicleTracker
from letvic.runtime.transport import Endpoints, Inbox, Publisher, Subscriber, open_session
from letvic.runtime.vehicle import VehicleLoop


@dataclass
class PairRun:
    vehicle: VehicleReport
    roadside: list[RoadsideReport]
    loop: VehicleLoop
    key: SigningKey
    endpoint: str
    extra: dict = field(default_factory=dict)


class Roadside:
    """One roadside unit: its own session, publisher, faulty link and loop thread."""

    def __init__(self, model, root, schedule, key, endpoint, plan=FaultPlan()):
        self.model, self.dataset, self.schedule, self.key = model, open_dataset(root, split="val"), schedule, key
        self.session = open_session(Endpoints(connect=(endpoint,)))
        self.publisher = Publisher(self.session)
        self.link = FaultyLink(self.publisher.send, plan)
        self.stop = threading.Event()
        self.reports: list[RoadsideReport] = []
        self.thread: threading.Thread | None = None

    def start(self, clock, wait_matched_s: float = 5.0) -> Roadside:
        assert self.publisher.wait_matched(wait_matched_s), "the vehicle's subscriber never matched"
        self.thread = threading.Thread(target=lambda: self.reports.append(run_roadside(
            self.model, self.dataset, self.schedule, self.key, self.link.send, clock, stop=self.stop)), daemon=True)
        self.thread.start()
        return self

    def kill(self) -> None:
        """Stop at once: the loop ends, undelivered messages are lost, the session goes."""
        self.stop.set()
        self.thread.join(10)
        self.link.close(flush_s=0.0)
        self.session.close()
        self.closed = True

    def close(self) -> None:
        if getattr(self, "closed", False):
            return
        if self.thread is not None:
            self.thread.join(20)
        self.link.close()
        self.session.close()
        self.closed = True


def run_pair(make_model, root, plan=FaultPlan(), speed=1.0, max_age_s=1.0, during=None, guard=GuardConfig(),
             lead_s=0.5) -> PairRun:
    """Replay ``root``'s val split through both loops; ``during(context)`` runs in a thread alongside (attackers,
    a restart); returns the reports."""
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    vehicle_model = make_model()
    vehicle_session = open_session(Endpoints(listen=(endpoint,)))
    inbox = Inbox(guard.max_bytes)
    subscriber = Subscriber(vehicle_session, inbox)
    dataset = open_dataset(root, split="val")
    schedule = ReplaySchedule.of(dataset)
    key = SigningKey.generate()
    msg_guard = MessageGuard([key.trusted()], model_id(vehicle_model), roadside_shapes(vehicle_model), guard)
    roadside = Roadside(make_model(), root, schedule, key, endpoint, plan)
    clock = ReplayClock(time.time() + lead_s, speed)
    roadside.start(clock)
    loop = VehicleLoop(VehicleTracker(vehicle_model), dataset, schedule, msg_guard, inbox, clock, max_age_s)
    context = dict(endpoint=endpoint, clock=clock, schedule=schedule, key=key, make_model=make_model, root=root,
                   units=[roadside], plan=plan)
    side = threading.Thread(target=during, args=(context,), daemon=True) if during is not None else None
    if side is not None:
        side.start()
    try:
        report = loop.run()
    finally:
        if side is not None:
            side.join(20)
        for unit in context["units"]:
            unit.close()
        subscriber.close()
        vehicle_session.close()
    return PairRun(report, [r for u in context["units"] for r in u.reports], loop, key, endpoint, context)
