"""MAVLink 2 message signing (https://mavlink.io/en/guide/message_signing.html) for our links and the built-in SITL.

pymavlink packs and parses the signature block (``MAVLink.signing``, ``MAVLink_message.sign_packet``); this module
keys it and replaces one part of it. Checked against the spec and the C reference (``mavlink_helpers.h``
``mavlink_signature_check``), pymavlink 2.4.50's ``MAVLink.check_signature`` records a stream's timestamp *before*
it compares the signature: one forged frame (any signature) with a far-future timestamp and a victim's (link id,
sysid, compid) makes every later genuine frame of that stream "old", a denial of service needing no key. Its local
timestamp also only moves by one tick per frame sent, not with a clock. So:

- ``check_signature``: signature first (constant-time compare), then replay: a known stream's timestamp must
  increase; a new stream's may be at most one minute (6,000,000 x 10 us) behind our own timestamp; only a frame
  that passes both updates the stream and our timestamp (spec "Accepting signed packets").
- ``ClockedSigning``: our timestamp is max(last used + 1, the clock), in 10 us since the signing epoch, 1 January 2015 UTC (spec
  "Timestamp"): monotonic, and near what other systems expect of a new stream.
- One state (key, timestamp, stream table) per system, shared by every parser of that system's links, so a frame
  replayed on another link or from another address is refused too (spec: "signing_streams ... common to all
  channels in order to prevent inter-channel replay attacks").

Keys: 32 bytes, given as 64 hex digits (``--signing-key``, ``MISSION_SIGNING_KEY``) or in a file holding those 64
hex digits or the 32 raw bytes (``--signing-key-file``). Nothing here puts a key, or any part of it, in a message.
"""

from __future__ import annotations

import hashlib
import hmac
import os
import struct
import time
import types
from collections import Counter
from collections.abc import Callable, Iterable, Mapping
from pathlib import Path
from typing import Any

from mavshared.errors import MissionError

KEY_LEN = 32
#: environment variable holding the key as 64 hex digits (keeps it out of ``ps``; docs/flight.md "Signing")
KEY_ENV = "MISSION_SIGNING_KEY"
_EPOCH_2015_S = 1420070400  # 1 January 2015 00:00 UTC, the signing timestamp's epoch
#: a new stream may start this far (10 us units) behind our own timestamp: one minute (spec; mavlink_helpers.h)
NEW_STREAM_WINDOW = 6000 * 1000
MSG_ID_HEARTBEAT = 0
MSG_ID_RADIO_STATUS = 109
MSG_ID_RADIO = 166
MSG_ID_ADSB_VEHICLE = 246
MSG_ID_COLLISION = 247
#: what a signing vehicle still takes unsigned: ArduPilot GCS_Signing.cpp ``accept_list`` (RADIO_STATUS, RADIO:
#: a SiK radio's own reports, it cannot sign); PX4 mavlink_sign_control.h ``unsigned_messages`` (RADIO_STATUS,
#: ADSB_VEHICLE, COLLISION). Neither takes HEARTBEAT, commands, mission, parameter or setpoint messages unsigned.
ACCEPT_UNSIGNED = {
    "ardupilot": frozenset({MSG_ID_RADIO_STATUS, MSG_ID_RADIO}),
    "px4": frozenset({MSG_ID_RADIO_STATUS, MSG_ID_ADSB_VEHICLE, MSG_ID_COLLISION}),
}
#: what our ground client takes unsigned from a signing link: the radios' RADIO_STATUS / RADIO only
CLIENT_ACCEPT_UNSIGNED = frozenset({MSG_ID_RADIO_STATUS, MSG_ID_RADIO})


class SigningKeyError(MissionError):
    """A key that is not 32 bytes (exit 2). The message names the option, never the key's text."""

    exit_code = 2


def timestamp_now() -> int:
    """The signing clock: 10 us units since 1 January 2015 UTC (spec "Timestamp")."""
    return max(0, int((time.time() - _EPOCH_2015_S) * 100_000))


def parse_key_hex(text: str, source: str) -> bytes:
    """64 hex digits -> the 32-byte key; SigningKeyError naming ``source`` (the text is never repeated)."""
    s = text.strip()
    if s[:2].lower() == "0x":
        s = s[2:]
    if len(s) != 2 * KEY_LEN:
        raise SigningKeyError(f"{source}: expected 64 hex digits (a 32-byte key), got {len(s)} characters")
    try:
        return bytes.fromhex(s)
    except ValueError:
        raise SigningKeyError(f"{source}: expected 64 hex digits (a 32-byte key), found a non-hex character") from None


def read_key_file(path: str | Path, source: str = "--signing-key-file") -> bytes:
    """A key file: exactly 32 raw bytes, or the 64 hex digits as text (surrounding whitespace allowed)."""
    p = Path(path)
    try:
        data = p.read_bytes()
    except OSError as exc:
        raise SigningKeyError(f"{source}: {p}: cannot read ({exc.strerror or type(exc).__name__})") from None
    if len(data) == KEY_LEN:
        return data
    try:
        text = data.decode("ascii")
    except UnicodeDecodeError:
        raise SigningKeyError(f"{source}: {p}: neither 32 raw bytes nor 64 hex digits ({len(data)} bytes)") from None
    return parse_key_hex(text, f"{source} {p}")


def key_from_options(
    key_hex: str | None,
    key_file: str | None,
    env: Mapping[str, str] | None = None,
    env_name: str | None = KEY_ENV,
    flag: str = "--signing-key",
) -> bytes | None:
    """The key of a command: ``--signing-key HEX``, ``--signing-key-file PATH`` or ``$MISSION_SIGNING_KEY``; None
    when none is given. Both options at once is an error (which one was meant?)."""
    if key_hex is not None and key_file is not None:
        raise SigningKeyError(f"{flag} and {flag}-file: give one of them")
    if key_hex is not None:
        return parse_key_hex(key_hex, flag)
    if key_file is not None:
        return read_key_file(key_file, f"{flag}-file")
    if env_name:
        value = (os.environ if env is None else env).get(env_name)
        if value:
            return parse_key_hex(value, env_name)
    return None


class ClockedSigning:
    """The signing state of one system (pymavlink's ``MAVLinkSigning`` fields), with a clock-driven timestamp and
    counters of what was refused. Shared by all of that system's encoders and parsers."""

    def __init__(
        self, secret_key: bytes, *, link_id: int = 0, sign_outgoing: bool = True, accept_unsigned: Iterable[int] = ()
    ):
        if len(secret_key) != KEY_LEN:
            raise SigningKeyError(f"signing key: {len(secret_key)} bytes, expected {KEY_LEN}")
        self.secret_key = bytes(secret_key)
        self.link_id = int(link_id) & 0xFF
        self.sign_outgoing = sign_outgoing
        self._timestamp = timestamp_now()
        self.stream_timestamps: dict[tuple[int, int, int], int] = {}
        self.accept_unsigned_ids = frozenset(accept_unsigned)
        self.allow_unsigned_callback: Callable[[Any, int], bool] = self._allow_unsigned
        # pymavlink's counters (its decode() increments them) and ours
        self.sig_count = self.badsig_count = self.goodsig_count = self.unsigned_count = self.reject_count = 0
        self.replayed = 0
        self.refused_unsigned: Counter[int] = Counter()  # msg id -> unsigned frames refused
        self.refused_bad_signature: Counter[int] = Counter()  # msg id -> wrongly signed or replayed frames refused
        self._last_check_failed = False

    def __repr__(self) -> str:  # never the key
        return f"ClockedSigning(link_id={self.link_id}, streams={len(self.stream_timestamps)})"

    @property
    def timestamp(self) -> int:
        """Our timestamp: never behind the clock (pymavlink adds 1 after each frame it signs)."""
        now = timestamp_now()
        if now > self._timestamp:
            self._timestamp = now
        return self._timestamp

    @timestamp.setter
    def timestamp(self, value: int) -> None:
        self._timestamp = max(self._timestamp, int(value))

    def _allow_unsigned(self, _mav: Any, msg_id: int) -> bool:
        """pymavlink calls this for an unsigned frame and for one whose signature check failed."""
        ok = msg_id in self.accept_unsigned_ids and not self._last_check_failed
        if self._last_check_failed:
            self.refused_bad_signature[msg_id] += 1
        elif not ok:
            self.refused_unsigned[msg_id] += 1
        self._last_check_failed = False
        return ok


def check_signature(self: Any, msgbuf: bytearray, src_system: int, src_component: int) -> bool:
    """Replaces ``MAVLink.check_signature`` of a parser (bound by ``install``): the spec's order, signature first."""
    signing: ClockedSigning = self.signing
    buf = bytes(msgbuf)
    ok = False
    if len(buf) > 13:
        link_id = buf[-13]
        tlow, thigh = struct.unpack("<IH", buf[-12:-6])
        ts = tlow + (thigh << 32)
        sig = hashlib.sha256(signing.secret_key + buf[:-6]).digest()[:6]
        if hmac.compare_digest(sig, buf[-6:]):
            key = (link_id, src_system, src_component)
            last = signing.stream_timestamps.get(key)
            if last is not None:
                ok = ts > last
            else:
                ok = ts + NEW_STREAM_WINDOW >= signing.timestamp
            if ok:
                signing.stream_timestamps[key] = ts
                signing.timestamp = ts  # max(ours, theirs)
            else:
                signing.replayed += 1
    signing._last_check_failed = not ok
    return ok


def install(mav: Any, signing: ClockedSigning) -> ClockedSigning:
    """Key one pymavlink ``MAVLink`` object (encoder and/or parser) with ``signing``; returns it."""
    mav.signing = signing
    mav.check_signature = types.MethodType(check_signature, mav)
    return signing


def setup_signing_message(
    mav: Any, target_system: int, target_component: int, key: bytes, initial_timestamp: int | None = None
) -> Any:
    """SETUP_SIGNING (msg 256) giving a vehicle ``key``, as MAVProxy's ``signing setup`` sends it (its timestamp:
    now). Send it only over a link you trust (USB, ArduPilot's SERIAL0): the key is in clear in it."""
    ts = timestamp_now() if initial_timestamp is None else int(initial_timestamp)
    return mav.setup_signing_encode(target_system, target_component, list(key), ts)


__all__ = [
    "ACCEPT_UNSIGNED",
    "CLIENT_ACCEPT_UNSIGNED",
    "ClockedSigning",
    "KEY_ENV",
    "SigningKeyError",
    "check_signature",
    "install",
    "key_from_options",
    "parse_key_hex",
    "read_key_file",
    "setup_signing_message",
    "timestamp_now",
]
