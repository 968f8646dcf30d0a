"""STATUSTEXT longer than its 50-byte field (issue #23): the built-in SITL sends it in chunks (MAVLink 2 ``id``,
``chunk_seq``, common.xml) as PX4 (streams/STATUSTEXT.hpp) and ArduPilot (GCS_Common.cpp send_textv) do, and the
product's reader joins them. Over real UDP against the built-in SITL in this process."""

from __future__ import annotations

from pathlib import Path

import pytest

from harness.builtin_sitl import start_sitl
from mavshared.statustext import StatusTextJoiner, chunks
from mission.config import load_config
from mission.flight.report.flightlog import FlightLog
from mission.flight.session.connect import connect
from mission.flight.session.session import VehicleSession
from mission.planning.pipeline import plan_mission

REPO = Path(__file__).resolve().parents[1]

LONG = {
    60: "Preflight Fail: Accel Sensor 0 missing, check the wiring",  # 57
    100: "x" * 100,  # exactly two fields
    130: "Arming denied: Resolve system health failures first; then check the estimator and the GNSS receiver.",
}


@pytest.fixture(scope="module")
def plan():
    return plan_mission(load_config(REPO / "configs" / "portal_crane.yaml"))


def test_chunks_as_each_autopilot_splits_them():
    text = b"a" * 100
    px4 = list(chunks(text, "px4", 9))
    ap = list(chunks(text, "ardupilot", 9))
    # PX4: stops after the chunk holding the end; ArduPilot: goes on while 50 or more bytes were left (an empty chunk)
    assert [(len(c), i, s) for c, i, s in px4] == [(50, 9, 0), (50, 9, 1)]
    assert [(len(c), i, s) for c, i, s in ap] == [(50, 9, 0), (50, 9, 1), (0, 9, 2)]
    # a text that fits: PX4 still gives it its id, ArduPilot id 0
    assert list(chunks(b"short", "px4", 3)) == [(b"short", 3, 0)]
    assert list(chunks(b"short", "ardupilot", 3)) == [(b"short", 0, 0)]


def test_a_lost_last_chunk_gives_out_what_came_when_the_next_text_starts():
    j = StatusTextJoiner()
    assert j.add((1, 1), 2, "a" * 50, 5, 0, 0.0) == []
    assert j.add((1, 1), 6, "next", 6, 0, 0.1) == [(2, "a" * 50), (6, "next")]
    assert j.add((1, 1), 4, "b" * 50, 7, 0, 0.2) == []
    assert j.flush(0.5) == [] and j.flush(1.3) == [(4, "b" * 50)]


@pytest.mark.parametrize("flavour", ["px4", "ardupilot"])
def test_long_texts_from_the_builtin_are_read_whole(plan, flavour):
    srv, url = start_sitl(plan, flavour, 5.0)
    link = connect(url, flavour=flavour, timeout_s=15.0)
    wire: list[tuple[int, int, str]] = []
    try:
        s = VehicleSession(link, FlightLog.create(None), speedup_hint=5.0)
        s.add_listener(lambda m: m.get_type() == "STATUSTEXT" and wire.append((m.id, m.chunk_seq, m.text)))
        s.request_streams()
        s.wait(lambda: s.clock.started, 10.0, "telemetry")
        for text in LONG.values():
            srv.autopilot._statustext(text)
        tail = "\t" if flavour == "px4" else ""  # PX4's event texts end in a tab (recording)
        want = [t + tail for t in LONG.values()]
        s.wait(lambda: all(w in [r["text"] for r in s.log.of("text")] for w in want), 10.0, "the long texts")
    finally:
        link.close()
        srv.stop()
    ids = {}
    for i, seq, _ in wire:
        ids.setdefault(i, []).append(seq)
    long_ids = [i for i, seqs in ids.items() if len(seqs) > 1]
    assert len(long_ids) == 3 and 0 not in long_ids, ids
    n_chunks = sorted(len(ids[i]) for i in long_ids)
    wire_len = sorted(len((t + tail).encode()) for t in LONG.values())
    expect = [n // 50 + (1 if n % 50 or flavour == "ardupilot" else 0) for n in wire_len]
    assert n_chunks == sorted(expect), (n_chunks, wire_len)
    assert all(ids[i] == list(range(len(ids[i]))) for i in long_ids)
