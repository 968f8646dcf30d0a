"""What the mission client measures of a link: its round-trip time (RFC 6298's estimator) and the share of requests
lost, which set how soon and how often a transfer re-sends on a lossy link."""

from __future__ import annotations

import math

from mission.flight.session.link import Link


class LinkQuality:
    """What the mission client has measured of one link: round-trip time and the share of requests lost.

    Round trip: RFC 6298's estimator (SRTT, RTTVAR; RTO = SRTT + max(4 RTTVAR, 20 ms), and at least 2 SRTT and
    50 ms), fed only by exchanges answered after their first send (Karn's rule: a reply after a re-send cannot be
    timed). At least 2 SRTT because a needless re-send is not free here: PX4 aborts a download when a request older
    than the previous one reaches it (MavlinkMissionManager::handle_mission_request_both, "Req. WP was
    unexpected"), which is what a re-sent request overtaken by the next one is. Loss: the share of sends
    that went unanswered, decayed per exchange (half-life ~35 exchanges), from a prior of 0 in 10. Kept on the Link
    (`quality_of`), so a fence upload starts with what the mission upload learnt.

    Why: the spec's fixed values [spec §Timeouts and Retries: 1500 ms, 250 ms for items, 5 retries] are defaults
    for a typical link; on a loopback they wait 5-30 times the round trip for a lost message, and at 30 % loss each
    way (51 % of exchanges fail) five retries lose one item of 55: a 200-item download failed nearly every time. So
    the re-send interval follows the measured round trip (never above the spec's value for the message), and the
    retry count grows with the measured loss until the chance that one item of the transfer exhausts it is below
    1e-3 (`retries_for`); the wall time a dead link takes to fail stays the spec's (timeout x (retries + 1)).
    """

    RTO_MIN_S = 0.05
    DECAY = 0.98
    MAX_RETRIES = 30
    FAIL_TARGET = 1e-3

    def __init__(self) -> None:
        self.srtt_s: float | None = None
        self.rttvar_s = 0.0
        self.sends = 10.0
        self.lost = 0.0

    def rtt_sample(self, rtt_s: float) -> None:
        if self.srtt_s is None:
            self.srtt_s, self.rttvar_s = rtt_s, rtt_s / 2.0
        else:
            self.rttvar_s = 0.75 * self.rttvar_s + 0.25 * abs(self.srtt_s - rtt_s)
            self.srtt_s = 0.875 * self.srtt_s + 0.125 * rtt_s

    def exchange(self, sends: int) -> None:
        """One request answered after `sends` sends (sends - 1 went unanswered)."""
        self.sends = self.sends * self.DECAY + sends
        self.lost = self.lost * self.DECAY + (sends - 1)

    @property
    def loss(self) -> float:
        """Share of sends unanswered (request or reply lost)."""
        return min(self.lost / self.sends, 0.95)

    def timeout_s(self, spec_s: float) -> float:
        """Re-send interval: the RTO once measured (within RTO_MIN_S and `spec_s`), the spec's value before."""
        if self.srtt_s is None:
            return spec_s
        rto = max(self.srtt_s + max(4.0 * self.rttvar_s, 0.02), 2.0 * self.srtt_s, self.RTO_MIN_S)
        return min(rto, spec_s)

    def retries_for(self, remaining: int, floor: int) -> int:
        """Re-sends allowed per request: the smallest n with loss^(n+1) * remaining <= FAIL_TARGET, within
        [floor, MAX_RETRIES]."""
        p = self.loss
        if p <= 0.0:
            return floor
        n = math.ceil(math.log(self.FAIL_TARGET / max(remaining, 1)) / math.log(p)) - 1
        return int(min(max(n, floor), max(self.MAX_RETRIES, floor)))


def quality_of(link: Link) -> LinkQuality:
    """The LinkQuality the mission client keeps for `link` (created on first use)."""
    q = link._mission_quality
    if q is None:
        q = LinkQuality()
        link._mission_quality = q
    return q
