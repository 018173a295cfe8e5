"""Servo protocols: every documented byte example, strict streaming decoders."""

import pytest

from smart_common import protocols as proto
from smart_common.exceptions import ProtocolError


def test_pololu_mode_absolute_example():
    assert proto.encode_pololu_absolute(0, 3000) == bytes.fromhex('80 01 04 00 17 38')
    assert proto.encode_target('pololu', 5, 500) == bytes.fromhex('80 01 04 05 03 74')
    assert proto.encode_target('pololu', 11, 5500) == bytes.fromhex('80 01 04 0b 2a 7c')


def test_pololu_mode_other_commands():
    assert proto.encode_pololu(0, 3, 0x4F) == bytes.fromhex('80 01 00 03 4f')  # on, range 15
    assert proto.encode_pololu(1, 2, 10) == bytes.fromhex('80 01 01 02 0a')
    assert proto.encode_pololu(2, 1, 127) == bytes.fromhex('80 01 02 01 7f')
    assert proto.encode_pololu(3, 1, 1, 0x7F) == bytes.fromhex('80 01 03 01 01 7f')
    with pytest.raises(ProtocolError):
        proto.encode_pololu(4, 0, 0x80, 0)
    with pytest.raises(ProtocolError):
        proto.encode_pololu(6, 0, 1)
    with pytest.raises(ProtocolError):
        proto.encode_pololu_absolute(0, 5501)
    with pytest.raises(ProtocolError):
        proto.encode_pololu_absolute(128, 3000)


def test_every_pololu_data_byte_below_0x80():
    for v in range(500, 5501):
        pkt = proto.encode_pololu_absolute(127, v)
        assert all(b < 0x80 for b in pkt[1:])


def test_mini_ssc_examples():
    assert proto.encode_mini_ssc(0, 127) == bytes.fromhex('ff 08 7f')  # 180 degree range: servo 8
    assert proto.encode_mini_ssc(7, 254) == bytes.fromhex('ff 0f fe')
    assert proto.encode_mini_ssc(0, 0, wide=False) == bytes.fromhex('ff 00 00')
    assert proto.encode_mini_ssc(8, 10) == bytes.fromhex('ff 18 0a')  # second controller: 24
    with pytest.raises(ProtocolError):
        proto.encode_mini_ssc(0, 255)
    assert proto.value_to_pulse('mini_ssc', 127) == 1500.0
    assert proto.value_to_pulse('mini_ssc', 0) == 1000.0 - 500.0


def test_maestro_examples():
    assert proto.encode_maestro_target(0, 6000) == bytes.fromhex('84 00 70 2e')  # 1500 us
    assert proto.encode_maestro_target(2, 4000) == bytes.fromhex('84 02 20 1f')  # 1000 us
    assert proto.encode_maestro_multi(0, [6000, 4000]) == bytes.fromhex('9f 02 00 70 2e 20 1f')
    assert proto.pulse_to_value('maestro', 1500) == 6000
    with pytest.raises(ProtocolError):
        proto.encode_maestro_target(24, 6000)


def test_pose_encoding_and_sizes():
    chans = {c: proto.pulse_to_value('maestro', 1500) for c in range(12)}
    assert proto.encode_pose('maestro', chans)[:3] == bytes([0x9F, 12, 0])
    assert proto.bytes_per_pose('maestro', range(12)) == 3 + 24
    assert proto.bytes_per_pose('mini_ssc', range(12)) == 36
    assert proto.bytes_per_pose('pololu', range(12)) == 72
    split = proto.encode_pose_commands('maestro', {0: 6000, 1: 6000, 5: 6000})
    assert [c[0] for c in split] == [0x9F, 0x84]


@pytest.mark.parametrize('protocol', proto.PROTOCOLS)
def test_round_trip_any_split(protocol):
    values = {c: proto.pulse_to_value(protocol, 1000 + 50 * c) for c in range(9)}
    stream = proto.encode_pose(protocol, values) * 3
    for chunk in (1, 2, 5, 7, len(stream)):
        dec = proto.make_decoder(protocol)
        got = []
        for i in range(0, len(stream), chunk):
            got += dec.feed(stream[i:i + chunk])
        assert dec.errors == 0 and dec.pending == 0
        assert [(c.channel, c.value) for c in got] == list(values.items()) * 3
        for c in got:
            assert c.pulse_us == pytest.approx(proto.value_to_pulse(protocol, c.value))


def test_pololu_decoder_is_strict_and_resyncs():
    dec = proto.make_decoder('pololu')
    good = proto.encode_pololu_absolute(3, 3000)
    out = dec.feed(b'\x12\x34' + good)
    assert dec.errors == 1 and [c.channel for c in out] == [3]
    out = dec.feed(bytes.fromhex('80 02 04 00 17 38') + good)  # wrong device id
    assert dec.errors == 2 and len(out) == 1
    out = dec.feed(bytes.fromhex('80 01 04 00 7f 7f') + good)  # 16383 > 5500
    assert dec.errors == 3 and len(out) == 1
    out = dec.feed(bytes.fromhex('80 01 04 00 17') + good)  # cut short by a new start byte
    assert dec.errors == 4 and len(out) == 1
    out = dec.feed(bytes.fromhex('80 01 09 00 00') + good)
    assert dec.errors == 5 and len(out) == 1
    out = dec.feed(bytes.fromhex('80 01 03 00 01 7f 80 01 02 00 40 80 01 01 00 05'))
    assert [c.command for c in out] == ['set_position_8bit', 'set_position_7bit', 'set_speed']
    assert out[0].value == 255 and out[2].pulse_us is None


def test_mini_ssc_decoder_is_strict():
    dec = proto.make_decoder('mini_ssc')
    out = dec.feed(bytes.fromhex('01 02 ff 08 7f ff ff 09 10 ff 0a ff ff 18 00'))
    assert [(c.channel, c.value) for c in out] == [(0, 127), (1, 16), (8, 0)]
    assert dec.errors == 4  # 01 02; FF FF; pos FF; FF FF
    wide = proto.make_decoder('mini_ssc').feed(bytes.fromhex('ff 00 00 ff 08 00'))
    assert wide[0].pulse_us == pytest.approx(1500 - 127 * 1000 / 254)
    assert wide[1].pulse_us == pytest.approx(1500 - 127 * 2000 / 254)


def test_maestro_decoder_is_strict():
    dec = proto.make_decoder('maestro')
    out = dec.feed(bytes.fromhex('84 00 70 2e 9f 02 01 70 2e 20 1f 84 1f 00 00 84 00 70 9f 01 00 00 00 aa'))
    assert [(c.channel, c.value) for c in out] == [(0, 6000), (1, 6000), (2, 4000), (0, 0)]
    assert dec.errors == 3  # channel 31, 84 cut short, unsupported AA


def test_unknown_protocol():
    with pytest.raises(ProtocolError):
        proto.make_decoder('ssc32')


@pytest.mark.parametrize('protocol', proto.PROTOCOLS)
def test_decoder_recovers_after_any_garbage(protocol):
    from hypothesis import given, settings
    from hypothesis import strategies as st

    lo, hi = proto.value_range(protocol)

    @settings(max_examples=150, deadline=None)
    @given(garbage=st.binary(max_size=40), values=st.lists(st.integers(lo, hi), min_size=1, max_size=12),
           cut=st.integers(1, 9))
    def check(garbage, values, cut):
        pose = {c: v for c, v in enumerate(values)}
        valid = proto.encode_pose(protocol, pose)
        dec = proto.make_decoder(protocol)
        stream = garbage + valid
        got = []
        for i in range(0, len(stream), cut):
            got += dec.feed(stream[i:i + cut])
        tail = [(c.channel, c.value) for c in got[-len(values):]]
        assert tail == list(pose.items())
        assert dec.pending == 0

    check()
