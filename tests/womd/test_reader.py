"""The WOMD reader without TensorFlow: TFRecord framing with both CRCs, `Scenario` decoded from our schema subset,
streamed record by record; every bad input one line naming the file and the byte offset."""

import struct

import pytest

from ablate.womd.reader import scenarios, shards
from ablate.womd.tfrecord import WomdError, masked_crc, records, write
from helpers.womd import STEPS, scenario, shard_bytes


def test_a_shard_of_fifty_scenarios_reads_back_field_for_field(tmp_path):
    shard = tmp_path / "training.tfrecord-00000-of-00001"
    assert write(shard, shard_bytes(50)) == 50
    got = list(scenarios(shard))
    assert [s.scenario_id for _, _, s in got] == [f"synthetic-{i:04d}" for i in range(50)]
    assert [off for _, off, _ in got][:2] == [0, 12 + len(shard_bytes(1)[0]) + 4]
    s = got[7][2]
    assert s == scenario(7)  # every field of the subset, as built
    assert len(s.timestamps_seconds) == STEPS and s.current_time_index == 10 and s.sdc_track_index == 0
    kinds = {f.WhichOneof("feature_data") for f in s.map_features}
    assert kinds == {"lane", "road_line", "road_edge", "stop_sign", "crosswalk", "speed_bump", "driveway"}
    assert [ls.state for d in s.dynamic_map_states for ls in d.lane_states][29:31] == [6, 5]
    assert not s.tracks[2].states[3].valid and s.tracks[3].states[29].valid is False and s.tracks[3].states[30].valid
    assert list(s.map_features[0].lane.exit_lanes) == [2] and s.tracks_to_predict[0].track_index == 1


def test_the_crc_is_tensorflow_s_masked_crc32c():
    """The known CRC-32C of "123456789" is 0xE3069283; TensorFlow masks it by rotating 15 bits right and adding
    0xA282EAD8."""
    crc = 0xE3069283
    assert masked_crc(b"123456789") == (((crc >> 15) | (crc << 17)) + 0xA282EAD8) & 0xFFFFFFFF


def _shard(tmp_path, n=3):
    path = tmp_path / "s.tfrecord"
    write(path, shard_bytes(n))
    return path, [off for off, _ in records(path)]


def test_a_bad_crc_names_the_file_and_the_record_s_offset_after_the_good_records_streamed(tmp_path):
    path, offsets = _shard(tmp_path)
    raw = bytearray(path.read_bytes())
    raw[offsets[2] + 12 + 40] ^= 0xFF  # a byte of the third record's payload
    path.write_bytes(bytes(raw))
    it = records(path)
    assert [next(it)[0], next(it)[0]] == offsets[:2]  # streamed: the first two come before the bad one is read
    with pytest.raises(WomdError, match=rf"^{path}: byte {offsets[2]}: the record's CRC does not match"):
        next(it)


def test_a_bad_length_crc_and_a_truncated_record_say_so(tmp_path):
    path, offsets = _shard(tmp_path)
    raw = bytearray(path.read_bytes())
    raw[offsets[1] + 8] ^= 0x01  # the second record's length CRC
    (tmp_path / "len.tfrecord").write_bytes(bytes(raw))
    with pytest.raises(WomdError, match=rf"byte {offsets[1]}: the record length's CRC does not match"):
        list(records(tmp_path / "len.tfrecord"))
    (tmp_path / "cut.tfrecord").write_bytes(path.read_bytes()[: offsets[2] + 100])
    with pytest.raises(WomdError, match=rf"cut.tfrecord: byte {offsets[2]}: truncated record"):
        list(records(tmp_path / "cut.tfrecord"))
    (tmp_path / "head.tfrecord").write_bytes(path.read_bytes()[: offsets[1] + 5])
    with pytest.raises(WomdError, match=rf"byte {offsets[1]}: truncated record \(a header of 5 of 12 bytes\)"):
        list(records(tmp_path / "head.tfrecord"))


def test_a_record_that_is_not_a_scenario_names_its_offset(tmp_path):
    path = tmp_path / "x.tfrecord"
    example = b"\x0a\x05" + b"hello"  # framing fine, a message of another type (a tf.Example's first field)
    write(path, [shard_bytes(1)[0], example, struct.pack("<Q", 7) * 3])
    it = scenarios(path)
    next(it)
    with pytest.raises(WomdError, match=r"x.tfrecord: byte \d+: not a Scenario"):
        next(it)


def test_where_the_shards_are(tmp_path):
    a, b = tmp_path / "training.tfrecord-00001-of-00002", tmp_path / "training.tfrecord-00000-of-00002"
    for p in (a, b):
        write(p, shard_bytes(1))
    (tmp_path / "README.txt").write_text("not a shard")
    assert shards(tmp_path) == [b, a] and shards(a) == [a] and shards(tmp_path / "*-00001-*") == [a]
    (tmp_path / "empty").mkdir()
    with pytest.raises(WomdError, match="empty: no TFRecord shards"):
        shards(tmp_path / "empty")
    with pytest.raises(WomdError, match="no such file or folder"):
        shards(tmp_path / "nowhere")
    with pytest.raises(WomdError, match="the glob matches no file"):
        shards(tmp_path / "*.parquet")
