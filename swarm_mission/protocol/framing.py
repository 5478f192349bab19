"""One UDP datagram, parsed alone: what the agent's links and sitl_stub's endpoints share.

A datagram holds whole MAVLink frames. Parsed alone, junk in one (a stray 0xFD that starts a
"frame" of garbage) can never swallow the real frames of the next: after ``parse_buffer`` has
taken every complete frame, whatever is left in the codec's buffer is dropped and the parser is
set back to expect a new frame. pymavlink has no call for this; ``drop_partial_frame`` is the one
place that touches its parser state.
"""

from __future__ import annotations

from pymavlink.dialects.v20.ardupilotmega import HEADER_LEN_V1


def drop_partial_frame(codec) -> int:
    """Empty a pymavlink ``MAVLink`` codec's parse buffer; the number of bytes dropped (0: none)."""
    left = codec.buf_len()
    codec.buf = bytearray()
    codec.buf_index = 0
    codec.expected_length = HEADER_LEN_V1 + 2
    codec.have_prefix_error = False
    return left
