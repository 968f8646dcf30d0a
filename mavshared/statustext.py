"""STATUSTEXT texts longer than its 50-byte field: MAVLink 2's ``id`` and ``chunk_seq`` (common.xml: chunks of one
text share a non-zero id, numbered from 0; a NUL in the text marks the last chunk; id 0 is a text of one chunk),
split as each real autopilot splits them and joined as a ground station joins them.

- PX4 (mavlink streams/STATUSTEXT.hpp): every text takes the next id, even a short one; 50-byte chunks; it stops
  after the chunk that holds the end, so a text of exactly 50 k bytes ends in a full chunk without a NUL.
- ArduPilot (GCS_Common.cpp GCS::send_textv): id 0 for a text that fits, else the next non-zero id; 50-byte chunks,
  continuing while the text left was at least 50 bytes, so a text of exactly 50 k bytes ends in an empty chunk.
"""

from __future__ import annotations

from collections.abc import Iterator

TEXT_BYTES = 50
#: a text whose end never came (a lost last chunk, or PX4's full last chunk) is given out when the next text from
#: the same sender starts, or after this long (s, of the caller's clock)
PARTIAL_TIMEOUT_S = 1.0


def chunks(text: bytes, flavour: str, text_id: int) -> Iterator[tuple[bytes, int, int]]:
    """(chunk, id, chunk_seq) of ``text`` as the ``flavour``'s autopilot sends it; ``text_id`` is the id for a text
    that needs one (PX4: every text; ArduPilot: a text of more than one chunk)."""
    px4 = flavour == "px4"
    tid = text_id if px4 or len(text) > TEXT_BYTES else 0
    seq = 0
    while True:
        part = text[seq * TEXT_BYTES : (seq + 1) * TEXT_BYTES]
        yield part, tid, seq
        left = len(text) - seq * TEXT_BYTES  # before this chunk
        if tid == 0 or (left <= TEXT_BYTES if px4 else left < TEXT_BYTES):
            return
        seq += 1


class StatusTextJoiner:
    """Whole texts from STATUSTEXT chunks, per sender (system, component): ``add`` gives the texts it completes as
    (severity, text)."""

    def __init__(self) -> None:
        #: sender -> (id, severity, started, seq -> chunk)
        self._open: dict[tuple[int, int], tuple[int, int, float, dict[int, str]]] = {}

    def add(
        self, sender: tuple[int, int], severity: int, text: str, text_id: int, chunk_seq: int, now_s: float
    ) -> list[tuple[int, str]]:
        """``text``: the chunk as decoded, cut at its NUL (shorter than the field: the text's last chunk). Returns
        the texts this completes, oldest first: an unfinished one of the sender is given out as it stands when
        another id starts or when it timed out (``flush``)."""
        out = self.flush(now_s)
        ended = len(text.encode("utf-8", errors="replace")) < TEXT_BYTES
        if sender in self._open and (text_id == 0 or self._open[sender][0] != text_id):
            out.append(self._close(sender))
        if text_id == 0:
            return [*out, (severity, text)]
        self._open.setdefault(sender, (text_id, severity, now_s, {}))[3][int(chunk_seq)] = text
        if ended:
            out.append(self._close(sender))
        return out

    def flush(self, now_s: float | None = None) -> list[tuple[int, str]]:
        """The unfinished texts started ``PARTIAL_TIMEOUT_S`` before ``now_s`` (all of them with None)."""
        late = [s for s, (_, _, t0, _) in self._open.items() if now_s is None or now_s - t0 >= PARTIAL_TIMEOUT_S]
        return [self._close(s) for s in late]

    def _close(self, sender: tuple[int, int]) -> tuple[int, str]:
        _, severity, _, parts = self._open.pop(sender)
        return severity, "".join(parts[k] for k in sorted(parts))
