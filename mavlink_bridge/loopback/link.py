"""Bytes in, accepted messages out: decoding and MAVLink 2 signature checks for the vehicle.

The vehicle never lets a malformed packet raise out of its loop: pymavlink's parser runs in
robust mode (bad CRC, bad prefix and bad length become ``BAD_DATA`` messages), every rejection
is counted in `LinkCounters`.

Signature checking is done here rather than by pymavlink's ``MAVLink.check_signature`` because
that function records a stream's timestamp *before* it compares the signature: one forged packet
with a far-future timestamp would lock the real ground station out (every later genuine packet
looks like a replay). The MAVLink 2 signing spec accepts a packet only if the signature matches
and the timestamp is newer than the last accepted one of its stream ``(link id, system,
component)``; a new stream must be no more than one minute behind the vehicle's own timestamp.
"""

from __future__ import annotations

import hashlib
import hmac
import time
from dataclasses import dataclass, fields

from mavlink_bridge._mavlink import mavlink

__all__ = ["LinkCounters", "PacketGate", "signing_timestamp_now"]

_SIGNED = mavlink.MAVLINK_IFLAG_SIGNED
_SIGNATURE_LEN = mavlink.MAVLINK_SIGNATURE_BLOCK_LEN  # 13: link id, 6-byte timestamp, 6-byte sig
_EPOCH_2015 = 1420070400  # MAVLink signing timestamps count 10 us units since 2015-01-01
_NEW_STREAM_SLACK = 6_000_000  # one minute in 10 us units


def signing_timestamp_now() -> int:
    """The current MAVLink signing timestamp (10 us units since 2015-01-01 UTC)."""
    return int((time.time() - _EPOCH_2015) * 100_000)


@dataclass(frozen=True, kw_only=True)
class LinkCounters:
    """What the vehicle received and refused, since start.

    Attributes
    ----------
    packets_accepted : int
        Decoded, correctly signed (when signing) and handed to the protocol code.
    bad_crc : int
        Frames whose checksum did not match (corruption on the wire).
    bad_data : int
        Other undecodable bytes: bad prefix, bad length, unknown incompat flags.
    truncated : int
        Datagrams that ended in the middle of a frame.
    unknown_messages : int
        Well-formed frames with a message id this dialect does not know.
    rejected_unsigned : int
        Unsigned packets refused because signing is required.
    rejected_bad_signature : int
        Signed with another key (or tampered with).
    rejected_replay : int
        Correct signature but a timestamp not newer than the stream's last (or a new stream
        more than a minute in the past).
    send_errors : int
        Datagrams the OS refused to send (no route, peer gone).
    """

    packets_accepted: int = 0
    bad_crc: int = 0
    bad_data: int = 0
    truncated: int = 0
    unknown_messages: int = 0
    rejected_unsigned: int = 0
    rejected_bad_signature: int = 0
    rejected_replay: int = 0
    send_errors: int = 0

    @property
    def rejected_signing(self) -> int:
        """All signing rejections together."""
        return self.rejected_unsigned + self.rejected_bad_signature + self.rejected_replay


class PacketGate:
    """Decodes datagrams / stream chunks and applies the signing policy.

    Parameters
    ----------
    signing_key : bytes or None
        32-byte secret; when given, only correctly signed, fresh packets pass.
    own_signing : pymavlink MAVLinkSigning or None
        The sender's signing state, whose timestamp must not fall behind accepted ones.
    """

    def __init__(self, *, signing_key: bytes | None, own_signing=None) -> None:
        self._key = signing_key
        self._own = own_signing
        self._streams: dict[tuple[int, int, int], int] = {}
        self._counts = {f.name: 0 for f in fields(LinkCounters)}

    def counters(self) -> LinkCounters:
        """A snapshot of the counters."""
        return LinkCounters(**self._counts)

    def count(self, name: str) -> None:
        """Increment one counter (the caller's own events, e.g. send errors)."""
        self._counts[name] += 1

    @staticmethod
    def new_parser():
        """A pymavlink parser that reports bad bytes instead of raising."""
        parser = mavlink.MAVLink(None)
        parser.robust_parsing = True
        return parser

    def feed(self, parser, data: bytes, *, datagram: bool) -> list:
        """Accepted messages in `data`.

        With ``datagram=True`` a frame left incomplete at the end is counted as truncated and
        discarded (UDP datagrams never continue in the next one).
        """
        accepted = []
        try:
            messages = parser.parse_buffer(data) or []
        except mavlink.MAVError:  # robust mode reports most errors; the rest land here
            self._counts["bad_data"] += 1
            messages = []
        for message in messages:
            kind = message.get_type()
            if kind == "BAD_DATA":
                reason = str(getattr(message, "reason", ""))
                self._counts["bad_crc" if "CRC" in reason else "bad_data"] += 1
                continue
            if self._key is not None and not self._signature_ok(message):
                continue
            if kind == "UNKNOWN" or kind.startswith("UNKNOWN_"):
                self._counts["unknown_messages"] += 1
                continue
            self._counts["packets_accepted"] += 1
            accepted.append(message)
        if datagram and parser.buf_len() > 0:
            self._counts["truncated"] += 1
            parser.buf = bytearray()
            parser.buf_index = 0
            parser.expected_length = mavlink.HEADER_LEN_V1 + 2
        return accepted

    def _signature_ok(self, message) -> bool:
        header = message.get_header()
        buf = bytes(message.get_msgbuf())
        if not (header.incompat_flags & _SIGNED) or len(buf) < _SIGNATURE_LEN + 12:
            self._counts["rejected_unsigned"] += 1
            return False
        assert self._key is not None  # only called with signing on
        expected = hashlib.sha256(self._key + buf[:-6]).digest()[:6]
        if not hmac.compare_digest(expected, buf[-6:]):
            self._counts["rejected_bad_signature"] += 1
            return False
        link_id = buf[-_SIGNATURE_LEN]
        timestamp = int.from_bytes(buf[-12:-6], "little")
        stream = (link_id, header.srcSystem, header.srcComponent)
        last = self._streams.get(stream)
        own_ts = self._own.timestamp if self._own is not None else 0
        if (last is not None and timestamp <= last) or (
            last is None and timestamp + _NEW_STREAM_SLACK < own_ts
        ):
            self._counts["rejected_replay"] += 1
            return False
        self._streams[stream] = timestamp
        if self._own is not None and timestamp > self._own.timestamp:
            self._own.timestamp = timestamp
        return True
