"""Reading the vehicle's lists back with the MAVLink mission protocol, client (GCS) side [spec §Download a Mission
from the Vehicle]: MISSION_REQUEST_LIST -> MISSION_COUNT -> (MISSION_REQUEST_INT -> MISSION_ITEM_INT)* -> our
MISSION_ACK, each request re-sent as the link's measured round trip and loss need (link_quality.py)."""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import replace
from typing import Any

from mavshared.mission_item import MISSION_TYPE_MISSION, MissionItem, mission_type_name
from mission.flight.session.link import Link, mavlink
from mission.flight.transfer.link_quality import LinkQuality, quality_of
from mission.flight.transfer.mission_transfer import (
    BACKOFF,
    DEFAULT_TIMEOUT_S,
    ITEM_TIMEOUT_S,
    MAV_MISSION_ACCEPTED,
    MAX_RESTARTS,
    MAX_RETRIES,
    SHORT_NAMES,
    GaveUp,
    Progress,
    TransferCounters,
    TransferReport,
    cancel_transfer,
    check_mission_type,
    of_type,
    refused,
    timed_out,
    transfer_report,
)


def download(
    link: Link,
    mission_type: int = MISSION_TYPE_MISSION,
    *,
    timeout_s: float = DEFAULT_TIMEOUT_S,
    item_timeout_s: float = ITEM_TIMEOUT_S,
    retries: int = MAX_RETRIES,
    restarts: int = MAX_RESTARTS,
    progress: Progress | None = None,
) -> list[MissionItem]:
    """Read the vehicle's `mission_type` items back [spec §Download a Mission from the Vehicle].

    MISSION_REQUEST_LIST (re-sent after `timeout_s`, up to `retries`) -> MISSION_COUNT, then one
    MISSION_REQUEST_INT per seq, in order, each re-sent after the measured round trip (`LinkQuality`; before a
    measurement `item_timeout_s`), as often as the measured loss needs (at least `retries`); duplicated, late and
    out-of-sequence items are dropped. Legacy MISSION_ITEM replies are accepted and converted. Ends with our
    MISSION_ACK ACCEPTED (sent three times on a lossy link: a lost one leaves PX4 busy for its 5 s timeout). When
    the vehicle gives up mid-transfer (MISSION_ACK ERROR: PX4 aborts on a late duplicate request; CANCELLED; or no
    answer while its HEARTBEATs still come) the download starts again, up to `restarts` times. Items are returned
    as the vehicle holds them (on ArduPilot, seq 0 of a MISSION is home).
    """
    return download_with_report(
        link,
        mission_type,
        timeout_s=timeout_s,
        item_timeout_s=item_timeout_s,
        retries=retries,
        restarts=restarts,
        progress=progress,
    )[0]


def download_with_report(
    link: Link,
    mission_type: int = MISSION_TYPE_MISSION,
    *,
    timeout_s: float = DEFAULT_TIMEOUT_S,
    item_timeout_s: float = ITEM_TIMEOUT_S,
    retries: int = MAX_RETRIES,
    restarts: int = MAX_RESTARTS,
    progress: Progress | None = None,
) -> tuple[list[MissionItem], TransferReport]:
    """`download`, also returning the TransferReport (retries used, restarts, time taken, link estimate)."""
    check_mission_type(mission_type)
    t0 = time.monotonic()
    c = TransferCounters()
    q = quality_of(link)
    for attempt in range(restarts + 1):
        try:
            items = _download_once(link, mission_type, timeout_s, item_timeout_s, retries, c, q, progress)
            return items, replace(transfer_report(mission_type, len(items), t0, c, q), operation="download")
        except GaveUp as gave_up:
            if attempt == restarts:
                raise gave_up.error from None
            c.restarts += 1
            if progress is not None:
                progress(f"{SHORT_NAMES[mission_type]} read-back restarted", 0, 0)
    raise AssertionError("unreachable")


def _exchange(
    link: Link,
    msg_out: Any,
    types: tuple[str, ...],
    accept: Callable[[Any], bool],
    spec_timeout_s: float,
    tries: int,
    retries: int,
    silence_s: float,
    q: LinkQuality,
    c: TransferCounters,
    on_ack: Callable[[Any], bool],
    counter: str,
) -> tuple[Any, int, float]:
    """Send `msg_out` until a message of `types` that `accept`s comes: (it, sends, wall time taken). Re-sent after
    the measured round trip, backing off; gives up (None) after `tries` sends once the spec's own budget for the
    message has passed (`spec_timeout_s` x (`retries` + 1): a short outage is ridden out as a fixed-timeout client
    would), or after `silence_s`. MISSION_ACKs go to `on_ack` (which raises for errors). Feeds `q` (Karn's rule:
    timed only when answered after the first send); counts sends in `c.<counter>`, HEARTBEATs in `c.heartbeat_s`."""
    wait_s = q.timeout_s(spec_timeout_s)
    start = time.monotonic()
    spec_budget_s = spec_timeout_s * (retries + 1)
    wanted = types + ("MISSION_ACK", "HEARTBEAT")
    k = 0
    while True:
        link.send(msg_out)
        k += 1
        setattr(c, counter, getattr(c, counter) + 1)
        sent_s = time.monotonic()
        deadline = sent_s + wait_s
        while True:
            msg = link.recv_match(
                wanted,
                max(0.0, deadline - time.monotonic()),
                condition=lambda m: m.get_type() != "MISSION_ACK" or on_ack(m),
            )
            if msg is None:
                break
            if msg.get_type() == "HEARTBEAT":
                c.heartbeat_s = time.monotonic()
            elif msg.get_type() != "MISSION_ACK" and accept(msg):
                if k == 1:
                    q.rtt_sample(time.monotonic() - sent_s)
                q.exchange(k)
                return msg, k, time.monotonic() - start
        elapsed = time.monotonic() - start
        if elapsed >= silence_s or (k >= tries and elapsed >= spec_budget_s):
            return None, k, elapsed
        c.timeouts += 1
        wait_s = min(wait_s * BACKOFF, max(spec_timeout_s, q.timeout_s(spec_timeout_s)))


def _download_once(
    link: Link,
    mission_type: int,
    timeout_s: float,
    item_timeout_s: float,
    retries: int,
    c: TransferCounters,
    q: LinkQuality,
    progress: Progress | None,
) -> list[MissionItem]:
    link.drain()
    ts, tc = link.target_system, link.target_component
    silence_s = timeout_s * (retries + 1)
    cond = of_type(mission_type)

    def list_ack(m) -> bool:
        if not cond(m) or m.type == mavlink.MAV_MISSION_INVALID_SEQUENCE:  # not an answer to a list request: see
            return False  # item_ack
        if m.type != MAV_MISSION_ACCEPTED:
            raise refused(link, "download", mission_type, m.type, where="in reply to MISSION_REQUEST_LIST")
        return False  # stale

    reply, sends, waited = _exchange(
        link,
        link.mav.mission_request_list_encode(ts, tc, mission_type),
        ("MISSION_COUNT",),
        cond,
        timeout_s,
        q.retries_for(1, retries) + 1,
        retries,
        silence_s,
        q,
        c,
        list_ack,
        "count_sends",
    )
    if reply is None:
        raise timed_out(
            link,
            f"no MISSION_COUNT for MISSION_REQUEST_LIST ({mission_type_name(mission_type)})",
            timeout_s,
            sends - 1,
            waited,
        )
    count = reply.count
    items: list[MissionItem] = []
    for seq in range(count):

        def item_ack(m, seq=seq) -> bool:
            if not cond(m):
                return False
            if m.type != MAV_MISSION_ACCEPTED:
                err = refused(
                    link,
                    "download",
                    mission_type,
                    m.type,
                    where=f"in reply to MISSION_REQUEST_INT seq {seq} of {count}",
                )
                # PX4: a late duplicate request made it abort ("Req. WP was unexpected"). ArduPilot answers a
                # request beyond what it holds with INVALID_SEQUENCE and a MISSION_COUNT of its real size
                # (MissionItemProtocol get_item): its list is not the one counted (a rally read-back right after
                # the upload, real ArduCopter in a suite run); it also NACKs so a late duplicate of an uploaded item.
                # Either way: start again from MISSION_REQUEST_LIST
                if m.type in (
                    mavlink.MAV_MISSION_ERROR,
                    mavlink.MAV_MISSION_OPERATION_CANCELLED,
                    mavlink.MAV_MISSION_INVALID_SEQUENCE,
                ):
                    raise GaveUp(err)
                raise err
            return False

        def is_item(m: Any, seq: int = seq) -> bool:
            return cond(m) and m.seq == seq

        tries = q.retries_for(count - seq, retries) + 1
        got, sends, waited = _exchange(
            link,
            link.mav.mission_request_int_encode(ts, tc, seq, mission_type),
            ("MISSION_ITEM_INT", "MISSION_ITEM"),
            is_item,
            item_timeout_s,
            tries,
            retries,
            silence_s,
            q,
            c,
            item_ack,
            "item_sends",
        )
        if got is None:
            err = timed_out(
                link,
                f"no MISSION_ITEM_INT for seq {seq} of {count} ({mission_type_name(mission_type)})",
                item_timeout_s,
                sends - 1,
                waited,
            )
            if time.monotonic() - c.heartbeat_s < silence_s:
                raise GaveUp(err)  # the vehicle is there but no longer in our transfer (PX4 idle after 5 s)
            cancel_transfer(link, mission_type)
            raise err
        items.append(MissionItem.from_msg(got))
        if progress is not None:
            progress(f"{SHORT_NAMES[mission_type]} read-back", seq + 1, count)
    ack = link.mav.mission_ack_encode(ts, tc, MAV_MISSION_ACCEPTED, mission_type)
    for _ in range(3 if q.loss > 0.02 else 1):
        link.send(ack)
    return items
