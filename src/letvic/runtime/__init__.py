"""The cooperative runtime: LET-VIC's roadside and vehicle halves as two programs over a real transport.

- :mod:`letvic.runtime.split`: the model cut at its message boundary (roadside features, vehicle inputs);
- :mod:`letvic.runtime.tracker`: the vehicle half over a stream of sweeps (state per sequence, results entries);
- :mod:`letvic.runtime.message`: the versioned, signed binary message and its strict parser;
- :mod:`letvic.runtime.codec_payload`: the payload of a version-2 (message codec) message and its zstandard stage;
- :mod:`letvic.runtime.keys`: Ed25519 key pairs (``letvic keys``) and key ids;
- :mod:`letvic.runtime.guard`: what the vehicle accepts (trusted keys, replay and time windows), counted by reason;
- :mod:`letvic.runtime.transport`: eclipse-zenoh sessions, publisher and subscriber;
- :mod:`letvic.runtime.faults`: a lossy / late / reordering / duplicating link for tests and demos;
- :mod:`letvic.runtime.replay`: the schedule and clock on which both sides replay a recorded root;
- :mod:`letvic.runtime.roadside`, :mod:`letvic.runtime.vehicle`: the two programs' loops;
- :mod:`letvic.runtime.figures`: latency percentiles, counters and the status line;
- :mod:`letvic.runtime.options`: the flags both commands share; :mod:`letvic.runtime.launch`: both as processes.

docs/runtime.md explains the commands (``letvic keys``, ``roadside``, ``vehicle``, ``cooperate``).
"""
