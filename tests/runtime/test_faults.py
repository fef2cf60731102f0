"""Fault tests on loopback (zenoh on 127.0.0.1, no scouting): loss, delay, reordering, duplicates, hostile traffic,
a roadside stopped and restarted. In every case the vehicle tracks every one of its frames, and what it refused is
counted by reason. Counts are bounded by seeded fault plans; each run replays 2 s at real time."""

import threading
import time

import pytest

from letvic.runtime.faults import FaultPlan, FaultyLink
from letvic.runtime.guard import GuardConfig
from letvic.runtime.keys import SigningKey
from letvic.runtime.message import encode, model_id
from letvic.runtime.split import roadside_features
from letvic.runtime.transport import Endpoints, Publisher, open_session

from .conftest import reporting_tiny_model
from .loopback import Roadside, run_pair

FRAMES = 20
# counts allow the last message of a run to be still in flight when the vehicle's last frame is done


def assert_every_frame(run, frames=FRAMES):
    r = run.vehicle
    assert r.frames == r.expected_frames == frames
    assert [p.frame_id for p in run.loop.tracking] == [s.frame_id for s in run.loop.schedule.vehicle]
    assert len(run.loop.detection) == frames and r.fused_frames + r.vehicle_only_frames == frames


def rejected(run):
    return {k: v for k, v in run.vehicle.rejected.items() if v}


def test_the_faulty_link_alone():
    got = []
    link = FaultyLink(got.append, FaultPlan(drop=0.3, seed=7))
    for i in range(100):
        link.send(bytes([i]))
    assert link.counts.dropped + len(got) == 100 and 15 <= link.counts.dropped <= 45
    assert got == sorted(got)  # no delay: in order, at once
    again = []
    twin = FaultyLink(again.append, FaultPlan(drop=0.3, seed=7))
    for i in range(100):
        twin.send(bytes([i]))
    assert again == got  # seeded

    late = []
    link = FaultyLink(lambda d: late.append((time.monotonic(), d)), FaultPlan(delay_s=0.1, reorder=0.5,
                                                                              reorder_delay_s=0.05, duplicate=0.5))
    t0 = time.monotonic()
    for i in range(20):
        link.send(bytes([i]))
    link.close(flush_s=2.0)
    c = link.counts
    assert len(late) == c.delivered == 20 + c.duplicated and c.reordered >= 3 and c.duplicated >= 3
    assert min(t for t, _ in late) - t0 >= 0.095
    order = [d[0] for _, d in late]
    assert order != sorted(order)  # overtaken
    with pytest.raises(ValueError, match="probability"):
        FaultPlan(drop=1.5)


def test_a_clean_link_fuses_every_frame_of_two_sequences(stream_root):
    run = run_pair(reporting_tiny_model, stream_root)
    assert_every_frame(run, 40)
    sent = sum(r.sent for r in run.roadside)
    assert sent == 40 and 39 <= run.vehicle.accepted <= 40 and rejected(run) == {}  # the last may be in flight
    assert run.vehicle.fused_frames >= 36  # a frame may run before its (30 ms older) message arrived
    assert 25 <= sorted(run.vehicle.age_ms)[len(run.vehicle.age_ms) // 2] <= 140


def slow_vehicle_model():
    """The reporting tiny model whose vehicle step takes at least 40 ms more (its roadside features do not):
    slower than sweeps every 20 ms on any machine, however fast its CPU runs the tiny model."""
    model = reporting_tiny_model()
    step = model.step

    def slow_step(*args, **kwargs):
        time.sleep(0.04)
        return step(*args, **kwargs)

    model.step = slow_step
    return model


def test_a_vehicle_behind_its_sweeps_tracks_every_frame_and_still_fuses_their_messages(stream_root):
    run = run_pair(slow_vehicle_model, stream_root, speed=5.0)  # sweeps every 20 ms: faster than its steps
    assert_every_frame(run, 40)
    r = run.vehicle
    assert sorted(r.end_to_end_ms)[-1] > 300  # it fell behind
    assert r.fused_frames >= 36 and max(r.age_ms) < 140  # each frame fused its own message (30 ms), or the one before


def test_ten_percent_loss(short_root):
    plan = FaultPlan(drop=0.1, seed=3)
    run = run_pair(reporting_tiny_model, short_root, plan)
    assert_every_frame(run)
    dropped = run.extra["units"][0].link.counts.dropped
    assert 1 <= dropped <= 6 and FRAMES - dropped - 1 <= run.vehicle.accepted <= FRAMES - dropped
    assert rejected(run) == {}
    assert max(run.vehicle.age_ms) >= 120  # a lost message: the frame fuses the previous one, 100 ms older


def test_300_ms_added_delay(short_root):
    run = run_pair(reporting_tiny_model, short_root, FaultPlan(delay_s=0.3))
    assert_every_frame(run)
    r = run.vehicle
    assert r.vehicle_only_frames >= 1  # nothing has arrived yet at the first frame(s)
    ages = sorted(r.age_ms)
    # 330 ms on a machine where the vehicle keeps up (a vehicle running behind finds younger messages)
    assert 130 <= ages[len(ages) // 2] <= 600 and min(r.transport_ms) >= 290
    assert rejected(run) == {}


def test_reordering(short_root):
    run = run_pair(reporting_tiny_model, short_root, FaultPlan(reorder=0.4, reorder_delay_s=0.25, seed=1))
    assert_every_frame(run)
    reordered = run.extra["units"][0].link.counts.reordered
    assert reordered >= 3 and run.vehicle.out_of_order >= reordered - 3  # the last ones may arrive after the end
    assert run.vehicle.accepted >= FRAMES - 3 and rejected(run) == {}  # late but new messages are not replays


def test_duplicates_are_refused_as_replays(short_root):
    run = run_pair(reporting_tiny_model, short_root, FaultPlan(duplicate=0.5, seed=2))
    assert_every_frame(run)
    duplicated = run.extra["units"][0].link.counts.duplicated
    assert duplicated >= 4 and duplicated - 1 <= rejected(run)["replayed"] <= duplicated
    assert set(rejected(run)) == {"replayed"} and run.vehicle.accepted >= FRAMES - 1


def test_forged_replayed_stale_truncated_malformed_and_oversized_messages(short_root):
    injected = {}

    def attack(context):
        session = open_session(Endpoints(connect=(context["endpoint"],)))
        publisher = Publisher(session)
        publisher.wait_matched(5)
        model = reporting_tiny_model()
        dataset = context["units"][0].dataset
        sweep = context["schedule"].infrastructure[0]
        features = roadside_features(model, dataset.infrastructure_frame(sweep.frame_id))
        key = context["key"]
        genuine = encode(features, key, 10**17, model_id(model))  # a number far above the unit's
        old = encode(features, key, 10**17 - 5, model_id(model), sent_ns=time.time_ns() - 10**10)
        mallory = encode(features, SigningKey.generate(), 10**17 + 1, model_id(model))
        tampered = bytearray(genuine)
        tampered[-100] ^= 0xFF  # a payload byte
        kinds = {"forged": [mallory, bytes(tampered)], "replayed": [genuine] * 3, "stale": [old],
                 "malformed": [genuine[:-100], genuine[:40], genuine[:-1]], "oversized": [genuine + bytes(10**6)]}
        context["clock"].wait(0.4)
        for kind, messages in kinds.items():
            for data in messages:
                publisher.send(data)
                time.sleep(0.02)
            injected[kind] = len(messages)
        injected["replayed"] -= 1  # the first copy of the genuine message is accepted
        time.sleep(0.2)
        publisher.close()
        session.close()

    size = 512 * 1024  # the tiny model's messages are about 90 kB
    run = run_pair(reporting_tiny_model, short_root, during=attack, guard=GuardConfig(max_bytes=size, window_s=2.0))
    assert_every_frame(run)
    assert rejected(run) == injected
    assert FRAMES <= run.vehicle.accepted <= FRAMES + 1  # the unit's 20 and the injected genuine one
    assert run.vehicle.fused_frames >= FRAMES - 3


def test_the_roadside_stopped_mid_run_and_restarted(short_root):
    def restart(context):
        clock, first = context["clock"], context["units"][0]
        clock.wait(0.7)
        first.kill()
        clock.wait(1.2)
        second = Roadside(reporting_tiny_model(), context["root"], context["schedule"], context["key"],
                          context["endpoint"])
        context["units"].append(second)
        second.start(clock)

    run = run_pair(reporting_tiny_model, short_root, during=restart, max_age_s=0.3)
    assert_every_frame(run)
    first, second = run.roadside
    assert 3 <= first.sent <= 10 and second.sent >= 3 and second.late_skipped >= 4
    total = first.sent + second.sent
    assert total - 1 <= run.vehicle.accepted <= total and rejected(run) == {}  # not taken for replays
    assert run.vehicle.vehicle_only_frames >= 2  # the frames while it was away, once the last message aged out


@pytest.mark.slow
def test_every_fault_at_once(stream_root):
    plan = FaultPlan(drop=0.1, delay_s=0.3, reorder=0.2, duplicate=0.2, seed=5)
    run = run_pair(reporting_tiny_model, stream_root, plan)
    assert_every_frame(run, 40)
    counts = run.extra["units"][0].link.counts
    delivered = counts.offered - counts.dropped
    assert delivered - 6 <= run.vehicle.accepted <= delivered  # up to 550 ms late: the last ones arrive after the end
    assert set(rejected(run)) <= {"replayed"} and rejected(run).get("replayed", 0) <= counts.duplicated
