"""`uav-ground record` against the MCAP reference readers: a recording of the simulator (clock,
truth, camera images and infos) opens with the Python `mcap` reader, has its summary, zstd chunks and
indexes, and every message of every channel decodes with `mcap-ros2-support` from the ros2msg
schema in the file. A recorder killed with SIGKILL leaves a file the streaming reader takes up to the
last flushed chunk, and `uav-ground recover` turns it into a complete file."""

import os
import signal
import socket
import subprocess
import time
from collections import Counter
from pathlib import Path

from mcap.exceptions import McapError
from mcap.reader import make_reader
from mcap.stream_reader import StreamReader
from mcap.records import Channel, Message, Schema
from mcap_ros2.decoder import DecoderFactory

ROOT = Path(__file__).resolve().parents[2]
GROUND = os.environ.get("UAV_GROUND", str(ROOT / "target/debug/uav-ground"))
SIM = os.environ.get("UAV_SIM", str(ROOT / "target/debug/uav-sim"))


def free_port():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def record_sim(out, recorder_args, sim_seconds, kill_after=None):
    """Runs the recorder listening on a free port and the simulator connected to it."""
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    rec = subprocess.Popen([GROUND, "--insecure", "--listen", endpoint, "record", str(out), *recorder_args],
                           stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    time.sleep(0.5)
    sim = subprocess.Popen([SIM, "--insecure", "--connect", endpoint, "--world", str(ROOT / "config/worlds/plant_20x10.json"),
                            "--rgb-rate", "2", "--mavlink-port", str(free_port()), "--no-gcs-link"],
                           stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        if kill_after is not None:
            time.sleep(kill_after)
            rec.send_signal(signal.SIGKILL)
        rec.wait(timeout=sim_seconds + 30)
    finally:
        sim.send_signal(signal.SIGTERM)
        sim.wait(timeout=10)
    return rec


def test_a_recording_decodes_on_every_channel(tmp_path):
    out = tmp_path / "sim.mcap"
    rec = record_sim(out, ["--duration-s", "4"], 4)
    assert rec.returncode == 0, rec.stdout.read()
    counts = Counter()
    with open(out, "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        summary = reader.get_summary()
        assert summary.statistics.message_count > 0
        assert summary.chunk_indexes and all(c.compression == "zstd" for c in summary.chunk_indexes)
        assert reader.get_header().profile == "ros2"
        for schema, channel, message, decoded in reader.iter_decoded_messages():
            assert schema.encoding == "ros2msg" and channel.message_encoding == "cdr"
            counts[(channel.topic, schema.name)] += 1
            if channel.topic == "sim/clock":
                assert decoded.clock.sec >= 0
    topics = {t for t, _ in counts}
    for wanted in ["sim/clock", "sim/truth/1/pose", "uav/1/sensor/rgb", "uav/1/sensor/depth", "uav/1/sensor/rgb/info"]:
        assert wanted in topics, f"{wanted} missing from {sorted(topics)}"
    assert counts[("uav/1/sensor/rgb", "sensor_msgs/msg/Image")] >= 2
    assert sum(counts.values()) == summary.statistics.message_count


def test_a_killed_recorder_leaves_a_readable_file(tmp_path):
    out = tmp_path / "killed.mcap"
    record_sim(out, ["--flush-s", "0.3"], 6, kill_after=3.0)
    schemas, channels, decoded = {}, {}, 0
    factory = DecoderFactory()
    try:
        for record in StreamReader(open(out, "rb")).records:
            if isinstance(record, Schema):
                schemas[record.id] = record
            elif isinstance(record, Channel):
                channels[record.id] = record
            elif isinstance(record, Message):
                channel = channels[record.channel_id]
                decoder = factory.decoder_for(channel.message_encoding, schemas[channel.schema_id])
                decoder(record.data)
                decoded += 1
    except (McapError, EOFError):
        pass  # the unfinished tail
    assert decoded > 50, f"only {decoded} messages before the cut"
    # `uav-ground recover` makes it a complete file, summary and all, with those messages.
    fixed = tmp_path / "fixed.mcap"
    subprocess.run([GROUND, "recover", str(out), str(fixed)], check=True, capture_output=True, timeout=60)
    with open(fixed, "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        assert reader.get_summary().statistics.message_count >= decoded
        assert sum(1 for _ in reader.iter_decoded_messages()) >= decoded
