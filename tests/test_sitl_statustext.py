"""sitl/link/statustext.py: one STATUSTEXT sender for the autopilot, its mission server and executor (PX4: tab-terminated
texts with a counting id, as recorded; ArduPilot: id 0, no tab), and the three sharing it in the SITL."""

from __future__ import annotations

from mavshared.mavlink import common as mavlink
from sitl.autopilot.core import Autopilot, AutopilotConfig
from sitl.link.statustext import SEV_CRITICAL, StatusTextSender
from sitl.vehicle.dynamics import QuadrotorParams
from sitl.vehicle.simulator import Simulator


def _decode(msgs):
    return [(m.severity, m.text, m.id) for m in msgs]


def test_px4_texts_end_with_a_tab_and_count_ids_ardupilot_sends_id_0():
    mav = mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
    out: list = []
    px4 = StatusTextSender(out.append, mav, "px4", lambda: 1.5)
    px4("Armed by external command")
    px4("x" * 80, SEV_CRITICAL)
    # a long text in 50-byte chunks under one id (PX4 streams/STATUSTEXT.hpp)
    assert _decode(out) == [(6, "Armed by external command\t", 1), (2, "x" * 50, 2), (2, "x" * 30 + "\t", 2)]
    assert px4.sent == [(1.5, 6, "Armed by external command"), (1.5, 2, "x" * 80)]
    out.clear()
    ap = StatusTextSender(out.append, mav, "ardupilot", lambda: 0.0)
    ap("ArduPilot Ready")
    ap("Arm: Need Position Estimate", SEV_CRITICAL)
    assert _decode(out) == [(6, "ArduPilot Ready", 0), (2, "Arm: Need Position Estimate", 0)]


def test_the_mission_server_speaks_through_the_autopilots_sender():
    """A mission-server text and an autopilot text share one id sequence (PX4 flavour)."""
    out: list = []
    mav = mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
    ap = Autopilot(Simulator(QuadrotorParams()), AutopilotConfig(flavour="px4"), out.append, mav)
    ap._mission_server._statustext("Operation timeout", SEV_CRITICAL)
    ap._statustext("Takeoff detected")
    texts = [m for m in out if m.get_type() == "STATUSTEXT"]
    assert [(m.text, m.id) for m in texts][-2:] == [
        ("Operation timeout\t", texts[-2].id),
        ("Takeoff detected\t", texts[-2].id + 1),
    ]
    assert [t for _, _, t in ap.statustexts][-2:] == ["Operation timeout", "Takeoff detected"]
