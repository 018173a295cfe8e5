"""Framing of the legacy 7-byte protocol: decoder (any chunking, resync) and encoder."""

from __future__ import annotations

from hypothesis import assume, given, settings
from hypothesis import strategies as st
import pytest

from smart_gateway.codec import (
    MALFORMED_REPLY,
    Frame,
    FrameDecoder,
    FramingError,
    decode_reply,
    encode_notification,
    encode_reply,
    encode_request,
    encode_where,
)


def decode_all(data: bytes, chunks: list[int] | None = None) -> list:
    decoder = FrameDecoder()
    if chunks is None:
        return decoder.feed(data)
    out = []
    pos = 0
    for size in chunks:
        out += decoder.feed(data[pos:pos + size])
        pos += size
    out += decoder.feed(data[pos:])
    return out


def frames(events: list) -> list[Frame]:
    return [e for e in events if isinstance(e, Frame)]


def errors(events: list) -> list[FramingError]:
    return [e for e in events if isinstance(e, FramingError)]


# ---------------------------------------------------------------------- examples
def test_one_frame():
    assert decode_all(b'11,\x78,\x50%') == [Frame(1, 1, 120, 80)]


def test_raw_comma_and_percent_in_x_y_are_data_not_delimiters():
    assert decode_all(b'71,%,%%') == [Frame(7, 1, 0x25, 0x25)]
    assert decode_all(b'31,,,,%') == [Frame(3, 1, 0x2C, 0x2C)]
    assert decode_all(b'21,%,,%11,%,%%') == [Frame(2, 1, 0x25, 0x2C), Frame(1, 1, 0x25, 0x25)]


def test_split_byte_by_byte_and_concatenated():
    stream = b''.join(encode_request(c, r, c * 10, r * 7) for c in range(10) for r in range(10))
    decoder = FrameDecoder()
    got = []
    for b in stream:
        got += decoder.feed(bytes([b]))
        assert decoder.buffered < 7
    assert got == [Frame(c, r, c * 10, r * 7) for c in range(10) for r in range(10)]
    assert decode_all(stream) == got


def test_garbage_between_frames_is_one_error_per_run():
    stream = b'71,\x01,\x02%' + b'hello%world%' + b'72,\x03,\x04%' + b'%' + b'73,\x05,\x06%'
    events = decode_all(stream)
    assert events == [
        Frame(7, 1, 1, 2),
        FramingError("byte 3 is not ','"),
        Frame(7, 2, 3, 4),
        FramingError("byte 3 is not ','"),
        Frame(7, 3, 5, 6),
    ]


def test_garbage_without_percent_is_dropped_and_never_buffered():
    decoder = FrameDecoder()
    events = decoder.feed(b'x' * 100_000)
    assert events == [FramingError("byte 3 is not ','")]
    assert decoder.buffered == 0 and decoder.in_frame
    assert decoder.feed(b'y' * 1000 + b'%') == []  # same run: answered once
    assert decoder.feed(b'21,\x00,\x00%') == [Frame(2, 1, 0, 0)]
    assert not decoder.in_frame


def test_garbage_is_reported_before_seven_bytes_arrive():
    decoder = FrameDecoder()
    assert decoder.feed(b'71') == []
    assert decoder.feed(b'x') == [FramingError("byte 3 is not ','")]
    decoder = FrameDecoder()
    assert decoder.feed(b'71,\x00\x00') == [FramingError("byte 5 is not ','")]
    decoder = FrameDecoder()
    assert decoder.feed(b'71,\x00,\x00x') == [FramingError("byte 7 is not '%'")]


def test_frame_shaped_chunk_with_bad_digits_is_one_malformed_frame_each():
    bad = b'A1,%,%%'  # a raw '%' in X must not be taken for a terminator
    events = decode_all(bad + b'1B,\x00,\x00%' + b'71,\x01,\x01%')
    assert events == [
        FramingError('command or robot id is not an ASCII digit', frame_shaped=True),
        FramingError('command or robot id is not an ASCII digit', frame_shaped=True),
        Frame(7, 1, 1, 1),
    ]


def test_garbage_ending_without_percent_swallows_the_next_frame():
    # DESIGN.md: garbage is skipped up to the next '%' -- here the frame's own.
    events = decode_all(b'xy' + b'71,\x01,\x01%' + b'72,\x02,\x02%')
    assert frames(events) == [Frame(7, 2, 2, 2)]
    assert len(errors(events)) == 1


def test_stray_percent_before_a_frame():
    assert decode_all(b'%71,\x01,\x01%') == [FramingError("byte 3 is not ','"), Frame(7, 1, 1, 1)]


def test_encoder():
    assert encode_request(1, 1, 120, 80) == b'11,\x78,\x50%'
    assert encode_reply(2, 0, 0) == b'20,0,0%'
    assert encode_reply(3, 4, 8) == b'34,8,0%'
    assert encode_where(1, 255, 255) == b'71,\xff,\xff%'
    assert encode_notification(3, True) == b'13,D,0%'
    assert encode_notification(3, False) == b'13,F,0%'
    assert MALFORMED_REPLY == b'00,9,0%'
    with pytest.raises(ValueError, match='robot id must be one digit'):
        encode_reply(1, 10, 0)
    with pytest.raises(ValueError, match='X must be a byte'):
        encode_request(1, 1, 256, 0)


def test_decode_reply():
    assert decode_reply(b'71,\x78,\x50%').kind == 'where'
    assert (decode_reply(b'71,\x78,\x50%').x, decode_reply(b'71,\x78,\x50%').y) == (120, 80)
    assert decode_reply(b'13,D,0%').kind == 'done'
    assert decode_reply(b'13,F,0%').kind == 'failed'
    r = decode_reply(b'00,9,0%')
    assert (r.kind, r.status) == ('status', 9)
    assert 'malformed' in r.describe()
    assert decode_reply(b'xx').kind == 'invalid'
    assert 'not seen' in decode_reply(b'72,\xff,\xff%').describe()


# ---------------------------------------------------------------------- properties
valid_frames = st.builds(
    encode_request,
    st.integers(0, 9),
    st.integers(0, 9),
    st.integers(0, 255),
    st.integers(0, 255),
)

# A garbage run as the precondition of the "all frames found" property: any
# bytes without '%', then one '%' that ends the run (so resync lands exactly
# on the next segment), and not itself a valid frame.
garbage_runs = st.binary(max_size=24).map(lambda b: b.replace(b'%', b'') + b'%')


def is_valid_frame(b: bytes) -> bool:
    return len(b) == 7 and bool(frames(decode_all(b)))


segments = st.lists(st.one_of(st.tuples(st.just('frame'), valid_frames), st.tuples(st.just('garbage'), garbage_runs)),
                    max_size=40)


@settings(max_examples=400, deadline=None, database=None)
@given(st.binary(max_size=400), st.lists(st.integers(1, 30), max_size=40))
def test_any_stream_never_raises_and_chunking_does_not_matter(data, chunks):
    decoder = FrameDecoder()
    whole = decoder.feed(data)
    assert decoder.buffered < 7
    assert decode_all(data, chunks) == whole
    for event in whole:
        assert isinstance(event, Frame | FramingError)


@settings(max_examples=400, deadline=None, database=None)
@given(segments, st.lists(st.integers(1, 20), max_size=60))
def test_frames_embedded_in_garbage_are_all_found(segs, chunks):
    for kind, data in segs:
        assume(not (kind == 'garbage' and is_valid_frame(data)))
    # A final frame closes the last garbage run (a run still open at the end
    # of the stream may not have been judged yet: fewer than 3 bytes seen).
    segs = [*segs, ('frame', b'29,\x00,\x00%')]
    stream = b''.join(data for _, data in segs)
    events = decode_all(stream, chunks)
    expected = [Frame(d[0] - 48, d[1] - 48, d[3], d[5]) for kind, d in segs if kind == 'frame']
    assert frames(events) == expected
    # Between two consecutive frames: at least one error iff there was garbage,
    # and never more errors than garbage runs.
    groups_in: list[int] = [0]
    for kind, _ in segs:
        if kind == 'frame':
            groups_in.append(0)
        else:
            groups_in[-1] += 1
    groups_out: list[int] = [0]
    for event in events:
        if isinstance(event, Frame):
            groups_out.append(0)
        else:
            groups_out[-1] += 1
    assert len(groups_in) == len(groups_out)
    for n_in, n_out in zip(groups_in, groups_out, strict=True):
        assert (n_in > 0) == (n_out > 0)
        assert n_out <= n_in
