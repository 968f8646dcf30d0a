"""Writing the vehicle's lists with the MAVLink mission protocol, client (GCS) side, on pymavlink:
- upload [spec §Upload a Mission to the Vehicle]: MISSION_COUNT -> (MISSION_REQUEST_INT | MISSION_REQUEST)* answered
  with MISSION_ITEM_INT -> MISSION_ACK. The deprecated MISSION_REQUEST is answered with MISSION_ITEM_INT, as the spec
  says a receiver of MISSION_REQUEST should [spec §Deprecated Types: MISSION_ITEM]: PX4 right after boot and
  ArduPilot always ask with MISSION_REQUEST and both accept MISSION_ITEM_INT in reply;
- clear [spec §Clear Missions]: MISSION_CLEAR_ALL -> MISSION_ACK.
"""

from __future__ import annotations

import time
from collections.abc import Sequence

from mavshared.mission_item import MISSION_TYPE_ALL, MISSION_TYPE_MISSION, MissionItem, mission_type_name
from mission.flight.session.link import Link, mavlink
from mission.flight.transfer.link_quality import LinkQuality, quality_of
from mission.flight.transfer.mission_transfer import (
    BACKOFF,
    DEFAULT_TIMEOUT_S,
    MAV_MISSION_ACCEPTED,
    MAX_RESTARTS,
    MAX_RETRIES,
    SHORT_NAMES,
    GaveUp,
    MissionTransferError,
    Progress,
    TransferCounters,
    TransferReport,
    cancel_transfer,
    check_items,
    check_mission_type,
    of_type,
    refused,
    timed_out,
    transfer_report,
)

#: the least time a restart waits for the answers to the old transfer's last messages (the item sent ahead, which an
#: idle vehicle also answers; under two CPU burners they came after the restart's MISSION_COUNT)
SETTLE_MIN_S = 0.25


def upload(
    link: Link,
    items: Sequence[MissionItem],
    mission_type: int = MISSION_TYPE_MISSION,
    *,
    timeout_s: float = DEFAULT_TIMEOUT_S,
    retries: int = MAX_RETRIES,
    restarts: int = MAX_RESTARTS,
    progress: Progress | None = None,
) -> TransferReport:
    """Upload `items` (seq 0..N-1, all of `mission_type`) to the vehicle [spec §Upload a Mission to the Vehicle].

    Sends MISSION_COUNT and answers every MISSION_REQUEST_INT *and* deprecated MISSION_REQUEST with the
    requested MISSION_ITEM_INT, in whatever order and as often as the vehicle asks (a repeated request
    means our item was lost; a duplicated or late one is answered too, harmlessly). If no request comes, re-sends
    the last message (MISSION_COUNT, or the item of the highest seq requested and the one after it, which the
    vehicle stores if it was its request that was lost: ArduPilot's MissionItemProtocol::handle_mission_item and
    PX4's handle_mission_item_both take any item of the seq they expect) after the measured round trip
    (`LinkQuality`, backing off x1.5), as often as the measured loss needs; fails when nothing came for
    `timeout_s` x (`retries` + 1). Finishes on MISSION_ACK ACCEPTED once the last item was sent; a MISSION_ACK
    error raises MissionTransferError naming the result and the item it came after — except
    MAV_MISSION_INVALID_SEQUENCE, which the spec calls recoverable (ArduPilot NACKs a duplicate item that way and
    carries on), and a vehicle that gave up mid-transfer (MAV_MISSION_OPERATION_CANCELLED: ArduPilot's 8 s timeout;
    MAV_MISSION_ERROR in reply to a re-sent item: PX4 idle after its 5 s timeout; or silent while its HEARTBEATs
    still come): the whole transfer is started again, up to `restarts` times. Items are sent as they are:
    ArduPilot's seq-0 home is `upload_verified`'s job. `progress(label, done, total)` is told each new item.
    """
    check_mission_type(mission_type)
    items = check_items(items, mission_type)
    t0 = time.monotonic()
    c = TransferCounters()
    q = quality_of(link)
    for attempt in range(restarts + 1):
        try:
            _upload_once(link, items, mission_type, timeout_s, retries, c, q, progress)
            return transfer_report(mission_type, len(items), t0, c, q)
        except GaveUp as gave_up:
            if attempt == restarts:
                raise gave_up.error from None
            c.restarts += 1
            gave_up.wait(link)
            if progress is not None:
                progress(
                    f"{SHORT_NAMES[mission_type]} upload restarted ({gave_up.error.args[0].split(': ', 1)[-1]})",
                    0,
                    len(items),
                )
    raise AssertionError("unreachable")


def _upload_once(
    link: Link,
    items: list[MissionItem],
    mission_type: int,
    timeout_s: float,
    retries: int,
    c: TransferCounters,
    q: LinkQuality,
    progress: Progress | None,
) -> None:
    n = len(items)
    link.drain()
    count_msg = link.mav.mission_count_encode(link.target_system, link.target_component, n, mission_type)
    link.send(count_msg)
    c.count_sends += 1
    last_sent: MissionItem | None = None  # the item re-sent on a timeout: the highest seq requested
    last_seq_sent = False
    resent_after_last = False  # a timeout re-send happened after the final item went out
    silence_s = timeout_s * (retries + 1)
    heard_s = sent_s = time.monotonic()  # last message of the transfer from the vehicle; last send of ours
    heartbeat_s = heard_s  # last HEARTBEAT: the vehicle is still there even when the transfer is not
    sends = 1  # sends of the current message so far (Karn: time only the ones answered after the first)
    wait_s = q.timeout_s(timeout_s)
    done = 0
    seq_nack = None  # a MAV_MISSION_INVALID_SEQUENCE not yet followed by a request
    nack_s = 0.0  # when it came
    # A vehicle that re-requests forever must not hang us: bound the answers.
    max_answers = (n + 1) * (q.retries_for(n, retries) + 1) + 10
    answers = 0
    wanted = ("MISSION_REQUEST_INT", "MISSION_REQUEST", "MISSION_ACK", "HEARTBEAT")
    cond = of_type(mission_type)
    while True:
        now = time.monotonic()
        msg = link.recv_match(
            wanted, max(0.0, sent_s + wait_s - now), condition=lambda m: m.get_type() == "HEARTBEAT" or cond(m)
        )
        now = time.monotonic()
        if msg is not None and msg.get_type() == "HEARTBEAT":
            heartbeat_s = now
            continue
        if msg is None:
            if seq_nack is not None and now - nack_s >= min(
                silence_s, 2 * timeout_s * (1 + q.retries_for(n - done, 0))
            ):
                # the vehicle did not go on after its INVALID_SEQUENCE within two of our timeouts (ArduPilot
                # re-requests on a 1 s timer), more on a lossy link: it gave up
                err = refused(link, "upload", mission_type, seq_nack, item=last_sent)
                err.uncertain = resent_after_last
                raise err
            if now - heard_s >= silence_s:
                what = (
                    f"no MISSION_REQUEST for MISSION_COUNT={n}"
                    if last_sent is None
                    else f"no request or MISSION_ACK after {last_sent.describe()}"
                )
                err = timed_out(link, what, timeout_s, sends - 1, now - heard_s)
                err.uncertain = last_seq_sent
                if last_sent is not None and not last_seq_sent and now - heartbeat_s < silence_s:
                    raise GaveUp(err)  # still there, but not in our transfer any more
                cancel_transfer(link, mission_type)
                raise err
            c.timeouts += 1
            resent_after_last = last_seq_sent
            if last_sent is None:
                link.send(count_msg)
                c.count_sends += 1
            else:
                link.send(last_sent.to_msg(link.mav, link.target_system, link.target_component))
                c.item_sends += 1
                if last_sent.seq + 1 < n:
                    # ... and the next one: if it was the vehicle's request for it that was lost, the vehicle
                    # takes it (both store any item whose seq is the one they expect; ArduPilot would otherwise
                    # re-request only on its 1 s timer), and if it was our item, it takes both in order
                    ahead = items[last_sent.seq + 1]
                    link.send(ahead.to_msg(link.mav, link.target_system, link.target_component))
                    c.item_sends += 1
                    last_seq_sent = last_seq_sent or ahead.seq == n - 1
            sends += 1
            sent_s = now
            wait_s = min(wait_s * BACKOFF, max(timeout_s, q.timeout_s(timeout_s)))
            continue
        heartbeat_s = now
        kind = msg.get_type()
        if kind == "MISSION_ACK":
            if msg.type == MAV_MISSION_ACCEPTED:
                if n == 0 or last_seq_sent:
                    if sends == 1:
                        q.rtt_sample(now - sent_s)
                    q.exchange(sends)
                    return
                continue  # an ACCEPTED before we sent the last item is stale (an earlier transfer's)
            if msg.type == mavlink.MAV_MISSION_INVALID_SEQUENCE and last_sent is not None:
                # [spec §Errors]: out-of-sequence is recoverable. ArduPilot NACKs a duplicate item (our re-send
                # after a lost request) this way and then re-requests the item it expects: keep waiting.
                if seq_nack is None:
                    seq_nack, nack_s = msg.type, now
                continue
            where = f"in reply to MISSION_COUNT={n}" if last_sent is None else ""
            err = refused(link, "upload", mission_type, msg.type, item=last_sent, where=where)
            err.uncertain = resent_after_last
            if (
                last_sent is not None
                and not last_seq_sent
                and (
                    msg.type == mavlink.MAV_MISSION_OPERATION_CANCELLED
                    or (msg.type == mavlink.MAV_MISSION_ERROR and sends > 1)
                )
            ):
                raise GaveUp(err, settle_s=max(q.timeout_s(timeout_s), SETTLE_MIN_S))
            if last_sent is None and msg.type == mavlink.MAV_MISSION_ERROR:
                # busy: PX4 is still in a download whose final ACK it did not get ("IGN MISSION_COUNT: Busy"),
                # until its 5 s protocol timeout ("Operation timeout"): wait for that, or 2 s, and start again
                raise GaveUp(err, wait_for_text="Operation timeout")
            raise err
        seq = msg.seq
        if not 0 <= seq < n:
            continue  # not ours to answer (stale request of an earlier, longer transfer)
        heard_s = now
        seq_nack = None
        if kind == "MISSION_REQUEST":
            c.legacy += 1
        first_of_next = last_sent is None or seq > last_sent.seq
        if first_of_next or seq == 0:
            if sends == 1 and first_of_next:
                q.rtt_sample(now - sent_s)
            q.exchange(sends)
            sends = 1
            last_sent = items[seq]  # a request for seq 0 again: the vehicle restarted the transfer
            if seq + 1 > done:
                done = seq + 1
                if progress is not None:
                    progress(f"{SHORT_NAMES[mission_type]} upload", done, n)
        link.send(items[seq].to_msg(link.mav, link.target_system, link.target_component))
        c.item_sends += 1
        answers += 1
        sent_s = now
        wait_s = q.timeout_s(timeout_s)
        last_seq_sent = last_seq_sent or seq == n - 1
        resent_after_last = False
        if answers > max_answers:
            cancel_transfer(link, mission_type)
            raise MissionTransferError(
                f"{link.connection_string}: vehicle keeps re-requesting {mission_type_name(mission_type)} items "
                f"({answers} answers for {n} items): link too lossy or vehicle stuck"
            )


def clear(
    link: Link,
    mission_type: int = MISSION_TYPE_MISSION,
    *,
    timeout_s: float = DEFAULT_TIMEOUT_S,
    retries: int = MAX_RETRIES,
) -> None:
    """Delete the vehicle's `mission_type` items (MAV_MISSION_TYPE_ALL = 255 for all) [spec §Clear Missions].

    MISSION_CLEAR_ALL, re-sent after `timeout_s` up to `retries`, until MISSION_ACK; an error ACK raises.
    """
    check_mission_type(mission_type, allow_all=True)
    link.drain()
    msg_out = link.mav.mission_clear_all_encode(link.target_system, link.target_component, mission_type)
    condition = None if mission_type == MISSION_TYPE_ALL else of_type(mission_type)
    for _ in range(retries + 1):
        link.send(msg_out)
        ack = link.recv_match("MISSION_ACK", timeout_s, condition=condition)
        if ack is None:
            continue
        if ack.type == MAV_MISSION_ACCEPTED:
            return
        raise refused(link, "clear", mission_type, ack.type, where="in reply to MISSION_CLEAR_ALL")
    raise timed_out(
        link, f"no MISSION_ACK for MISSION_CLEAR_ALL ({mission_type_name(mission_type)})", timeout_s, retries
    )
