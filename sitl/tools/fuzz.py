"""A seeded MAVLink frame fuzzer, for the built-in SITL and for ``mission``'s link; the campaigns that
aim it at them are bench/fuzz_campaigns.py (bench/fuzz.py, tests/test_fuzz.py).

Why our own: the field's links carry noise (SiK radios at range), truncated datagrams and anyone's MAVLink; the
SITL and the client must drop what they cannot use and carry on. A frame generator that knows the wire format can
reach what random bytes never do: frames whose CRC is right but whose fields are not (NaN, inf, huge seq/count,
wrong target, unknown message ids), and every message the receiver acts on with random values.

Each ``Fuzzer.frame()`` is ``(kind, bytes)``, one of ``KINDS``:

* ``random``: random bytes, sometimes after a MAVLink 1/2 start byte (so the parser reads a header);
* ``valid``: a whole MAVLink 2 frame (right CRC) of one of ``messages``, fields random (edge values included:
  NaN, +-inf, +-3.4e38, 0, integer limits), target mostly ours, sometimes another system/component or broadcast;
* ``raw_payload``: a frame of a known message id with a right CRC over random payload bytes of random length
  (every bit pattern of every field, MAVLink 2's zero-trimmed payloads too short or too long);
* ``mavlink1``: a ``valid`` message packed as MAVLink 1;
* ``bad_crc``, ``bad_length``, ``truncated``, ``bitflip``: a ``valid`` frame damaged;
* ``unknown_id``: a well-formed MAVLink 2 frame of a message id the dialect does not have;
* ``signed``: a ``valid`` frame flagged signed with a random 13-byte signature (no key on the receiver);
* ``burst``: 2-6 frames of the kinds above in one datagram / one write.

CRC and header layout: https://mavlink.io/en/guide/serialization.html (x25 CRC over the header after the magic,
the payload and the message's CRC_EXTRA).
"""

from __future__ import annotations

import math
import random
import struct
from collections.abc import Iterator, Sequence
from typing import Any

from pymavlink.generator.mavcrc import x25crc

#: What the built-in SITL acts on (sitl/autopilot/core.py Autopilot._handle, sitl/mission/server.py handle).
SITL_INPUT = (
    "HEARTBEAT",
    "COMMAND_LONG",
    "COMMAND_INT",
    "SET_POSITION_TARGET_LOCAL_NED",
    "SET_POSITION_TARGET_GLOBAL_INT",
    "SET_MODE",
    "PARAM_REQUEST_LIST",
    "PARAM_REQUEST_READ",
    "PARAM_SET",
    "REQUEST_DATA_STREAM",
    "TIMESYNC",
    "MISSION_COUNT",
    "MISSION_ITEM_INT",
    "MISSION_ITEM",
    "MISSION_REQUEST_LIST",
    "MISSION_REQUEST_INT",
    "MISSION_REQUEST",
    "MISSION_ACK",
    "MISSION_CLEAR_ALL",
    "MISSION_SET_CURRENT",
    "MISSION_WRITE_PARTIAL_LIST",
    "MISSION_REQUEST_PARTIAL_LIST",
    "CAMERA_IMAGE_CAPTURED",
)
#: What ``mission`` reads from a vehicle (mission/flight: link, upload, limits, offboard, tracking, commands).
CLIENT_INPUT = (
    "HEARTBEAT",
    "COMMAND_ACK",
    "COMMAND_LONG",
    "MISSION_COUNT",
    "MISSION_ITEM_INT",
    "MISSION_ITEM",
    "MISSION_REQUEST_INT",
    "MISSION_REQUEST",
    "MISSION_ACK",
    "MISSION_CURRENT",
    "MISSION_ITEM_REACHED",
    "PARAM_VALUE",
    "HOME_POSITION",
    "GPS_GLOBAL_ORIGIN",
    "LOCAL_POSITION_NED",
    "GLOBAL_POSITION_INT",
    "ATTITUDE",
    "ATTITUDE_QUATERNION",
    "EXTENDED_SYS_STATE",
    "SYS_STATUS",
    "STATUSTEXT",
    "SYSTEM_TIME",
    "TIMESYNC",
    "CAMERA_IMAGE_CAPTURED",
    "CAMERA_FEEDBACK",
    "AUTOPILOT_VERSION",
    "POSITION_TARGET_LOCAL_NED",
    "GPS_RAW_INT",
    "VFR_HUD",
    "MESSAGE_INTERVAL",
    "CAMERA_INFORMATION",
    "ESTIMATOR_STATUS",
    "EKF_STATUS_REPORT",
)
#: Commands the SITL executes (sitl/autopilot/commands.py Commands._on_command), so random COMMAND_* reach the handlers.
SITL_COMMANDS = (16, 20, 21, 22, 176, 178, 179, 192, 193, 224, 300, 400, 510, 511, 512, 520, 2000, 2001)

KINDS = (
    "random",
    "valid",
    "raw_payload",
    "mavlink1",
    "bad_crc",
    "bad_length",
    "truncated",
    "bitflip",
    "unknown_id",
    "signed",
    "burst",
)
_WEIGHTS = (8, 30, 14, 5, 6, 5, 8, 6, 5, 3, 4)

_FLOAT_EDGES = (math.nan, math.inf, -math.inf, 0.0, -0.0, 1.0, -1.0, 3.4e38, -3.4e38, 1e-45, 1e7, -1e7, 1e9)
#: custom_mode values that select a mode (PX4: main << 16 | sub << 24, docs/sitl.md "Modes"; ArduCopter: the number),
#: so random DO_SET_MODE / SET_MODE reach offboard, AUTO, RTL and LAND with the rest of their fields random
_MODES = (
    1 << 16,
    3 << 16,
    6 << 16,
    4 << 16 | 2 << 24,
    4 << 16 | 3 << 24,
    4 << 16 | 4 << 24,
    4 << 16 | 5 << 24,
    4 << 16 | 6 << 24,
    0,
    3,
    4,
    5,
    6,
    9,
)
_INT_RANGES = {
    "uint8_t": (0, 255),
    "int8_t": (-128, 127),
    "uint16_t": (0, 65535),
    "int16_t": (-32768, 32767),
    "uint32_t": (0, 2**32 - 1),
    "int32_t": (-(2**31), 2**31 - 1),
    "uint64_t": (0, 2**64 - 1),
    "int64_t": (-(2**63), 2**63 - 1),
    "uint8_t_mavlink_version": (0, 255),
}


def _crc(header_after_magic: bytes, payload: bytes, crc_extra: int) -> bytes:
    crc = x25crc(header_after_magic + payload)
    crc.accumulate(bytes((crc_extra,)))
    return struct.pack("<H", crc.crc)


def frame_v2(
    msgid: int,
    payload: bytes,
    crc_extra: int,
    *,
    seq: int = 0,
    src_system: int = 255,
    src_component: int = 190,
    incompat_flags: int = 0,
) -> bytes:
    """A MAVLink 2 frame around ``payload`` (any bytes, at most 255) with the right CRC."""
    header = struct.pack(
        "<BBBBBBBHB",
        0xFD,
        len(payload),
        incompat_flags,
        0,
        seq & 0xFF,
        src_system & 0xFF,
        src_component & 0xFF,
        msgid & 0xFFFF,
        (msgid >> 16) & 0xFF,
    )
    return header + payload + _crc(header[1:], payload, crc_extra)


class Fuzzer:
    """Seeded frames for a receiver with ``dialect`` (a pymavlink v20 dialect module).

    ``messages``: names of the messages to build (``SITL_INPUT`` at the SITL, ``CLIENT_INPUT`` at the client).
    ``target``: the receiver's (system, component); ``source``: the (system, component) the frames claim.
    """

    def __init__(
        self,
        dialect: Any,
        seed: int,
        messages: Sequence[str] = SITL_INPUT,
        *,
        target: tuple[int, int] = (1, 1),
        source: tuple[int, int] = (255, 190),
        commands: Sequence[int] = SITL_COMMANDS,
        avoid_system: int | None = None,
        param_names: Sequence[str] = (),
    ):
        self.dialect = dialect
        self.rng = random.Random(seed)
        self.target = target
        self.source = source
        self.commands = tuple(commands)
        by_name = {cls.msgname: cls for cls in dialect.mavlink_map.values()}
        missing = [m for m in messages if m not in by_name]
        if missing:
            raise ValueError(f"messages: {', '.join(missing)} not in dialect {dialect.__name__}")
        self.classes = [by_name[m] for m in messages]
        self.all_classes = list(dialect.mavlink_map.values())
        self.known_ids = set(dialect.mavlink_map)
        self.mav = dialect.MAVLink(None, srcSystem=source[0], srcComponent=source[1])
        self.seq = 0
        self.counts = {k: 0 for k in KINDS}
        # a noise source beside a real vehicle: never that vehicle's system id, only the listed messages (no valid
        # frame of another kind, e.g. an autopilot HEARTBEAT a client could take for its vehicle's)
        self.avoid_system = avoid_system
        self.param_names = [n.encode() for n in param_names]  # param_id drawn from these (PARAM_SET reaches them)

    # ------------------------------------------------------------------------------------------ field values
    def _float(self) -> float:
        r = self.rng
        u = r.random()
        if u < 0.3:
            return r.choice(_FLOAT_EDGES)
        if u < 0.45:
            return float(r.randint(0, 6))  # flags, indices, booleans (arm = 1, base mode = 1)
        if u < 0.5:
            return float(r.choice(_MODES))
        return r.choice((r.uniform(-10, 10), r.uniform(-1e4, 1e4), r.uniform(-1e9, 1e9)))

    def _int(self, ftype: str) -> int:
        lo, hi = _INT_RANGES[ftype]
        r = self.rng
        u = r.random()
        if u < 0.3:
            return r.choice((lo, hi, 0, 1, hi // 2 + 1 if lo == 0 else -1))
        if u < 0.6:
            return r.randint(max(lo, 0), min(hi, 300))
        return r.randint(lo, hi)

    def _value(self, name: str, ftype: str, length: int) -> Any:
        r = self.rng
        if ftype == "char":
            if name == "param_id" and self.param_names and r.random() < 0.7:
                return r.choice(self.param_names)
            n = r.randint(0, length or 1)
            return bytes(r.randrange(256) if r.random() < 0.3 else r.randrange(32, 127) for _ in range(n))
        if length:
            return [self._value(name, ftype, 0) for _ in range(length)]
        if ftype in ("float", "double"):
            return self._float()
        v = self._int(ftype)
        if name == "target_system":
            return self._target_value(0, v)
        if name == "target_component":
            return self._target_value(1, v)
        if name == "command" and self.commands and r.random() < 0.8:
            return r.choice(self.commands)
        if name == "custom_mode" and r.random() < 0.5:
            return r.choice(_MODES)
        if name == "mission_type" and r.random() < 0.8:
            return r.choice((0, 1, 2, 255))
        return v

    def _target_value(self, i: int, random_value: int) -> int:
        u = self.rng.random()
        if u < 0.7:
            return self.target[i]
        if u < 0.85:
            return 0
        return random_value

    def message(self, cls: Any | None = None) -> Any:
        """One message of ``cls`` (default: a random one of ``messages``) with random field values."""
        cls = cls or self.rng.choice(self.classes)
        lengths = dict(zip(cls.ordered_fieldnames, cls.array_lengths))
        values = [self._value(n, t, lengths.get(n, 0)) for n, t in zip(cls.fieldnames, cls.fieldtypes)]
        return cls(*values)

    # ------------------------------------------------------------------------------------------ frames
    def _src(self) -> tuple[int, int]:
        if self.rng.random() < 0.85:
            return self.source
        s = self.rng.randrange(256)
        return (s if s != self.avoid_system else s ^ 0x80), self.rng.randrange(256)

    def _pack(self, msg: Any, mavlink1: bool = False) -> bytes:
        self.mav.srcSystem, self.mav.srcComponent = self._src()
        self.mav.seq = self.seq
        self.seq = (self.seq + 1) % 256
        return bytes(msg.pack(self.mav, force_mavlink1=mavlink1))

    def valid(self, mavlink1: bool = False) -> bytes:
        while True:
            try:
                return self._pack(self.message(), mavlink1)
            except (struct.error, OverflowError, ValueError, TypeError):
                continue  # a value pymavlink cannot encode (MAVLink 1 without extension room, ...): draw again

    def raw_payload(self) -> bytes:
        r = self.rng
        cls = (
            r.choice(self.classes) if r.random() < 0.8 or self.avoid_system is not None else r.choice(self.all_classes)
        )
        n = r.randint(0, 255)
        payload = bytes(r.randrange(256) for _ in range(n))
        s, c = self._src()
        self.seq = (self.seq + 1) % 256
        return frame_v2(cls.id, payload, cls.crc_extra, seq=self.seq, src_system=s, src_component=c)

    def unknown_id(self) -> bytes:
        r = self.rng
        while True:
            msgid = r.randrange(1 << 24) if r.random() < 0.5 else r.randrange(1, 60000)
            if msgid not in self.known_ids:
                break
        payload = bytes(r.randrange(256) for _ in range(r.randint(0, 64)))
        s, c = self._src()
        return frame_v2(msgid, payload, r.randrange(256), src_system=s, src_component=c)

    def _damaged(self, kind: str) -> bytes:
        r = self.rng
        buf = bytearray(self.valid(mavlink1=r.random() < 0.2))
        if kind == "bad_crc":
            buf[-1 - r.randrange(2)] ^= 1 + r.randrange(255)
        elif kind == "bad_length":
            buf[1] = (buf[1] + r.randint(1, 255)) & 0xFF
        elif kind == "truncated":
            buf = buf[: r.randrange(1, len(buf))]
        else:  # bitflip
            for _ in range(r.randint(1, 4)):
                buf[r.randrange(len(buf))] ^= 1 << r.randrange(8)
        return bytes(buf)

    def signed(self) -> bytes:
        buf = bytearray(self.valid())
        buf[2] |= 0x01  # MAVLINK_IFLAG_SIGNED: the CRC does not cover the signature, but it covers this flag
        body = bytes(buf[:-2])
        crc = x25crc(body[1:])
        crc.accumulate(bytes((self._crc_extra_of(buf),)))
        sig = bytes(self.rng.randrange(256) for _ in range(13))
        return body + struct.pack("<H", crc.crc) + sig

    def _crc_extra_of(self, buf: bytes | bytearray) -> int:
        msgid = buf[7] | buf[8] << 8 | buf[9] << 16
        cls = self.dialect.mavlink_map.get(msgid)
        return cls.crc_extra if cls is not None else 0

    def random_bytes(self) -> bytes:
        r = self.rng
        n = r.randint(1, 300)
        data = bytearray(r.randrange(256) for _ in range(n))
        if r.random() < 0.5:
            data[0] = r.choice((0xFD, 0xFE))
        return bytes(data)

    def frame(self, kind: str | None = None) -> tuple[str, bytes]:
        """One ``(kind, bytes)``; ``kind`` None draws one by weight."""
        r = self.rng
        kind = kind or r.choices(KINDS, _WEIGHTS)[0]
        self.counts[kind] += 1
        if kind == "random":
            return kind, self.random_bytes()
        if kind == "valid":
            return kind, self.valid()
        if kind == "mavlink1":
            return kind, self.valid(mavlink1=True)
        if kind == "raw_payload":
            return kind, self.raw_payload()
        if kind == "unknown_id":
            return kind, self.unknown_id()
        if kind == "signed":
            return kind, self.signed()
        if kind == "burst":
            parts = [self.frame(r.choice(KINDS[:-1]))[1] for _ in range(r.randint(2, 6))]
            return kind, b"".join(parts)
        return kind, self._damaged(kind)

    def frames(self, n: int) -> Iterator[tuple[str, bytes]]:
        for _ in range(n):
            yield self.frame()
