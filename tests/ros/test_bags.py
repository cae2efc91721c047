"""Bags of the graph's traffic (real rclpy, Fast DDS, rosbags' MCAP storage): the recorder keeps
every visible topic, latched ones included; what it wrote decodes to what was sent, with
rosbags and with an independent decoder (mcap_ros2, which reads only the bag's own schemas, as
Foxglove does); damaged bags and unwritable folders give clear errors and never stop the graph."""

from __future__ import annotations

import os
import re
import resource
import signal
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy, qos_profile_sensor_data
from ros_helpers import Graph, make_tiny_checkpoint, wait_for
from sensor_msgs.msg import Image, PointCloud2
from std_msgs.msg import Header, String

from gravmad_core.gravmap import COLUMNS
from gravmad_interfaces.action import RunEpisode
from gravmad_nodes.bags import BagError, BagWriter, read_messages, summarize
from gravmad_nodes.episode_client import EpisodeClient
from gravmad_nodes.conversions import cloud_to_gravmap, depth_to_metres, gravmap_to_cloud, image_to_numpy, \
    numpy_to_image
from gravmad_nodes.recorder_node import RecorderNode

LATCHED = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL)
GRAPH_TOPICS = {  # what an episode of the simulated graph publishes, at the least
    "/clock", "/joint_states", "/camera/color/image_raw", "/camera/aligned_depth_to_color/image_raw",
    "/camera/color/camera_info", "/camera/aligned_depth_to_color/camera_info", "/camera/pose", "/task_instruction",
    "/detector/context", "/detector/context_markers", "/gravmap/gravmap", "/policy/keypose", "/policy/episode_result",
    "/panda_arm_controller/joint_trajectory", "/sim_bridge/obstacles", "/sim_bridge/ground_truth",
    "/policy/status", "/executor/status", "/recorder/status"}


def independent_decode(bag: Path) -> dict[str, list]:
    """Every message of the bag by topic (a channel without messages too), decoded by mcap_ros2
    from the file's schemas alone."""
    with open(bag, "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        out: dict[str, list] = {channel.topic: [] for channel in reader.get_summary().channels.values()}
        for _, channel, _, decoded in reader.iter_decoded_messages():
            out[channel.topic].append(decoded)
    return out


def header(seconds: int) -> Header:
    h = Header(frame_id="panda_link0")
    h.stamp.sec = seconds
    return h


def test_the_recorder_keeps_every_topic_and_what_it_wrote_decodes_to_what_was_sent(graph: Graph, tmp_path) -> None:
    rng = np.random.default_rng(0)
    gravmap = rng.normal(size=(64, len(COLUMNS))).astype(np.float32)
    images = [rng.integers(0, 255, size=(12, 16, 3), dtype=np.uint8) for _ in range(5)]
    source = graph.node("bag_source")
    latched = source.create_publisher(PointCloud2, "/gravmap/gravmap", LATCHED)
    latched.publish(gravmap_to_cloud(gravmap, header(1)))  # before the recorder exists: latched, so kept
    camera = source.create_publisher(Image, "/camera/color/image_raw", 10)
    words = source.create_publisher(String, "/words", 10)
    source.create_publisher(String, "/_hidden/feedback", 10)
    bag = tmp_path / "episode.mcap"
    recorder = graph.add(RecorderNode(context=graph.context, parameter_overrides=[Parameter("output", value=str(bag))]))
    wait_for(lambda: {"/gravmap/gravmap", "/camera/color/image_raw", "/words"} <= set(recorder.counts), 20.0,
             "the recorder to subscribe to the source's topics")
    wait_for(lambda: recorder.counts["/gravmap/gravmap"] == 1, 10.0, "the latched GravMap")
    # its own latched status too: on a loaded machine it was matched after the last string
    wait_for(lambda: recorder.counts.get("/recorder/status") == 1, 20.0, "the recorder's own status")
    for k, image in enumerate(images):
        camera.publish(numpy_to_image(image, "rgb8", header(10 + k)))
    wait_for(lambda: recorder.counts["/camera/color/image_raw"] == 5, 10.0, "five images")
    for text in ("one", "two\tthree", "ü" * 1000):
        words.publish(String(data=text))
    wait_for(lambda: recorder.counts["/words"] == 3, 10.0, "three strings")
    assert not bag.exists()  # in place only once closed
    graph.nodes.remove(recorder)
    graph.executor.remove_node(recorder)
    recorder.destroy_node()

    summary = summarize(bag)
    counts = {t: s.count for t, s in summary.topics.items()}
    assert {t: counts.get(t) for t in ("/gravmap/gravmap", "/camera/color/image_raw", "/words", "/recorder/status")} \
        == {"/gravmap/gravmap": 1, "/camera/color/image_raw": 5, "/words": 3, "/recorder/status": 1}
    assert "/_hidden/feedback" not in counts
    assert summary.topics["/words"].type == "std_msgs/msg/String" and summary.size_bytes > 5 * images[0].nbytes
    assert [p.name for p in tmp_path.iterdir()] == ["episode.mcap"]  # no temporary left
    got: dict[str, list] = {}
    for topic, _, msg in read_messages(bag):
        got.setdefault(topic, []).append(msg)
    np.testing.assert_array_equal(cloud_to_gravmap(got["/gravmap/gravmap"][0]), gravmap)
    for k, (image, msg) in enumerate(zip(images, got["/camera/color/image_raw"])):
        np.testing.assert_array_equal(image_to_numpy(msg), image)
        assert msg.header.stamp.sec == 10 + k
    assert [m.data for m in got["/words"]] == ["one", "two\tthree", "ü" * 1000]
    decoded = independent_decode(bag)
    assert decoded["/words"][2].data == "ü" * 1000
    assert bytes(decoded["/camera/color/image_raw"][4].data) == images[4].tobytes()
    assert [f.name for f in decoded["/gravmap/gravmap"][0].fields] == [f.name for f in got["/gravmap/gravmap"][0].fields]
    with pytest.raises(BagError, match="exists already"):
        BagWriter(bag)


def test_damaged_bags_give_a_clear_error(tmp_path) -> None:
    writer = BagWriter(tmp_path / "whole.mcap")
    writer.add_topic("/words", "std_msgs/msg/String")
    for k in range(2000):
        writer.write("/words", k, bytes([0, 1, 0, 0, 4, 0, 0, 0]) + b"abc\x00")
    bag = writer.close()
    assert summarize(bag).topics["/words"].count == 2000
    bag.write_bytes(bag.read_bytes()[: bag.stat().st_size // 2])  # a copy cut short
    with pytest.raises(BagError, match="cannot read bag"):
        summarize(bag)
    with pytest.raises(BagError, match="cannot read bag"):
        list(read_messages(bag))
    with pytest.raises(BagError, match="no bag"):
        summarize(tmp_path / "nothing.mcap")
    with pytest.raises(BagError, match="an .mcap file"):
        BagWriter(tmp_path / "folder")
    info = subprocess.run([sys.executable, "-m", "gravmad_nodes.bags", "info", str(bag)], capture_output=True,
                          text=True, timeout=60)
    assert info.returncode == 2 and info.stderr.startswith("gravmad-bag: error: cannot read bag")
    assert "Traceback" not in info.stderr
    other = BagWriter(tmp_path / "other.mcap")
    with pytest.raises(ValueError, match="no interface files of package 'no_such_pkg'"):
        other.add_topic("/x", "no_such_pkg/msg/Thing")
    other.abort()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["whole.mcap"]


def test_a_bag_whose_header_cannot_be_written_leaves_no_temporary(tmp_path, monkeypatch) -> None:
    from gravmad_nodes import bags

    def full_disk(*args, **kwargs) -> None:
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(bags.McapWriter, "start", full_disk)
    with pytest.raises(OSError, match="No space left"):
        BagWriter(tmp_path / "episode.mcap")
    assert list(tmp_path.iterdir()) == []


def _recorder(output: Path, log: Path, file_limit: int | None = None) -> subprocess.Popen:
    def limit() -> None:
        if file_limit is not None:  # a disk that fills up: writes past the limit fail (EFBIG)
            signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
            resource.setrlimit(resource.RLIMIT_FSIZE, (file_limit, file_limit))

    return subprocess.Popen([sys.executable, "-m", "gravmad_nodes.recorder_node", "--ros-args", "-p",
                             f"output:={output}"], stdout=log.open("wb"), stderr=subprocess.STDOUT, preexec_fn=limit)


@pytest.mark.parametrize("case", ["unwritable folder", "full disk"])
def test_a_bag_that_cannot_be_written_is_reported_once_and_the_recorder_keeps_running(
        graph: Graph, tmp_path, case: str) -> None:
    statuses: list[str] = []
    probe = graph.node("bag_probe")
    probe.create_subscription(String, "/recorder/status", lambda m: statuses.append(m.data),
                              QoSProfile(depth=50, reliability=ReliabilityPolicy.RELIABLE,
                                         durability=DurabilityPolicy.TRANSIENT_LOCAL))
    images = probe.create_publisher(Image, "/camera/color/image_raw", 10)
    # /sys takes no folder, even from root (who may write a chmod 555 one); a small file size
    # limit fills the disk.
    folder = Path("/sys/gravmad_bags") if case == "unwritable folder" else tmp_path / "bags"
    proc = _recorder(folder / "episode.mcap", tmp_path / "recorder.log",
                     file_limit=None if case == "unwritable folder" else 2_000_000)
    try:
        noise = np.random.default_rng(0).integers(0, 255, size=(480, 640, 3), dtype=np.uint8)  # compresses not at all
        frame = numpy_to_image(noise, "rgb8", header(1))
        expected = "error: not recording" if case == "unwritable folder" else "error: recording stopped"
        wait_for(lambda: (images.publish(frame), any(s.startswith(expected) for s in statuses))[1], 60.0,
                 f"{expected!r} on /recorder/status")
        for _ in range(20):  # more traffic after the failure: no second report, no crash
            images.publish(frame)
        wait_for(lambda: proc.poll() is None and len(statuses) >= 1, 5.0, "the recorder alive")
        assert sum(s.startswith("error") for s in statuses) == 1, statuses
        assert proc.poll() is None
        wait_for(lambda: images.get_subscription_count() == 0, 20.0, "the recorder to stop taking messages")
    finally:
        proc.send_signal(signal.SIGINT)
        code = proc.wait(timeout=30)
    log = (tmp_path / "recorder.log").read_text(errors="replace")
    assert code == 0 and "Traceback" not in log, log
    # What could not be written is dropped: no bag and no temporary.
    assert not folder.exists() if case == "unwritable folder" else list(folder.iterdir()) == []


def test_bringup_records_an_episode_of_the_graph(tmp_path) -> None:
    """`gravmad-bringup --record BAG --task ...`: the bag holds every topic of the episode; the GravMaps
    and depth frames the test saw decode from it to the same arrays; stamps and counts agree. The
    policy's own per-episode bag (its record_dir parameter, a real robot's recording) holds it too."""
    checkpoint = make_tiny_checkpoint(tmp_path / "tiny")
    bag = tmp_path / "episode.mcap"
    graph = Graph()
    try:
        seen: dict[str, list] = {"/gravmap/gravmap": [], "/camera/aligned_depth_to_color/image_raw": []}
        probe = graph.node("bag_episode_probe")
        probe.create_subscription(PointCloud2, "/gravmap/gravmap", seen["/gravmap/gravmap"].append,
                                  QoSProfile(depth=50, reliability=ReliabilityPolicy.RELIABLE,
                                             durability=DurabilityPolicy.TRANSIENT_LOCAL))
        probe.create_subscription(Image, "/camera/aligned_depth_to_color/image_raw",
                                  seen["/camera/aligned_depth_to_color/image_raw"].append, qos_profile_sensor_data)
        run = subprocess.Popen(
            [sys.executable, "-m", "gravmad_nodes.bringup", "--graph", "sim", "--checkpoint", checkpoint,
             "--task", "push_button_light", "--seed", "3", "-p", "policy:max_steps:=2", "-p",
             "policy:sampling_steps:=2", "-p", f"policy:record_dir:={tmp_path / 'episodes'}", "--record", str(bag),
             "--gif", str(tmp_path / "front.gif")],
            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, env={**os.environ, "OMP_NUM_THREADS": "1"})
        try:
            out, _ = run.communicate(timeout=600)
        except subprocess.TimeoutExpired:
            run.terminate()  # bringup stops its nodes: none is left behind
            out, _ = run.communicate(timeout=60)
            pytest.fail(f"the episode did not end within 600 s:\n{out[-6000:]}")
    finally:
        graph.close()
    assert run.returncode in (0, 1), out[-6000:]  # an untrained policy may fail the episode
    assert "[episode] success: " in out, out[-6000:]
    written = re.search(r"\[recorder *\] bag .*: (\d+) messages on (\d+) topics \(recorder CPU [\d.]+ s\)", out)
    assert written, out[-6000:]

    summary = summarize(bag)
    assert GRAPH_TOPICS <= set(summary.topics), sorted(GRAPH_TOPICS - set(summary.topics))
    assert (summary.messages, len(summary.topics)) == (int(written[1]), int(written[2]))
    assert summary.topics["/policy/episode_result"].count == 1
    assert summary.topics["/gravmap/gravmap"].count == len(seen["/gravmap/gravmap"]) >= 1
    depth_stamps, info_stamps, last_log = [], set(), {}
    recorded: dict[str, list] = {t: [] for t in seen}
    for topic, log_ns, msg in read_messages(bag):
        assert log_ns >= last_log.get(topic, 0)  # in order on every topic
        last_log[topic] = log_ns
        if topic in recorded:
            recorded[topic].append(msg)
        if topic == "/camera/aligned_depth_to_color/image_raw":
            depth_stamps.append((msg.header.stamp.sec, msg.header.stamp.nanosec))
        elif topic == "/camera/aligned_depth_to_color/camera_info":
            info_stamps.add((msg.header.stamp.sec, msg.header.stamp.nanosec))
        elif topic == "/policy/episode_result":
            assert isinstance(msg, RunEpisode.Result) and msg.steps >= 1
    assert depth_stamps == sorted(depth_stamps) and len(set(depth_stamps)) == len(depth_stamps)
    assert len(set(depth_stamps) & info_stamps) >= 0.95 * len(depth_stamps)  # each frame with its camera_info
    for sent, kept in zip(seen["/gravmap/gravmap"], recorded["/gravmap/gravmap"]):
        np.testing.assert_array_equal(cloud_to_gravmap(kept), cloud_to_gravmap(sent))
    by_stamp = {(m.header.stamp.sec, m.header.stamp.nanosec): m for m in recorded["/camera/aligned_depth_to_color/image_raw"]}
    # The frames the test saw while the recorder recorded (both subscriptions are best effort).
    during = [m for m in seen["/camera/aligned_depth_to_color/image_raw"]
              if min(by_stamp) <= (m.header.stamp.sec, m.header.stamp.nanosec) <= max(by_stamp)]
    matched = [m for m in during if (m.header.stamp.sec, m.header.stamp.nanosec) in by_stamp]
    assert len(matched) >= 0.5 * len(during) > 0, (len(matched), len(during))
    for m in matched:
        np.testing.assert_array_equal(depth_to_metres(by_stamp[(m.header.stamp.sec, m.header.stamp.nanosec)]),
                                      depth_to_metres(m))
    decoded = independent_decode(bag)
    assert {t: len(v) for t, v in decoded.items()} == {t: s.count for t, s in summary.topics.items()}
    (episode_bag,) = (tmp_path / "episodes").iterdir()
    # The episode client resets the task itself and then sends the instruction: no task in the name.
    assert re.fullmatch(r"\d{8}-\d{6}-0001-instruction\.mcap", episode_bag.name), episode_bag.name
    assert re.search(r"\[policy\].*recorded the episode: bag .*: \d+ messages on \d+ topics", out), out[-6000:]
    own = summarize(episode_bag)
    assert {"/policy/keypose", "/gravmap/gravmap", "/camera/aligned_depth_to_color/image_raw", "/joint_states",
            "/detector/context", "/policy/status"} <= set(own.topics), sorted(own.topics)
    assert own.topics["/policy/keypose"].count == summary.topics["/policy/keypose"].count >= 1
    # Rerun reads it too: its ROS 2 decoders turn the camera into images and the GravMap into points.
    rerun = str(Path(sys.executable).parent / "rerun")
    subprocess.run([rerun, "mcap", "convert", str(bag), "-o", str(tmp_path / "episode.rrd")], check=True,
                   capture_output=True, timeout=120)
    chunks = subprocess.run([rerun, "rrd", "print", str(tmp_path / "episode.rrd")], check=True, capture_output=True,
                            text=True, timeout=120).stdout.splitlines()
    for entity, component in (("/gravmap/gravmap", "Points3D:positions"), ("/camera/color/image_raw", "Image:buffer"),
                              ("/camera/aligned_depth_to_color/image_raw", "DepthImage:buffer")):
        assert any(f" - {entity} - " in c and component in c for c in chunks), (entity, component)


def test_a_recorder_on_the_instruction_topic_does_not_pass_for_the_policy(graph: Graph) -> None:
    """The episode client waits for the policy itself: the recorder also reads /task_instruction, and an
    instruction sent before the policy started is ignored by it as a stale latched one (seen: a hung episode)."""
    reader = graph.node("instruction_reader")
    reader.create_subscription(String, "/task_instruction", lambda _: None, LATCHED)
    client = EpisodeClient()
    try:
        wait_for(lambda: client._instruction.get_subscription_count() == 1, 10.0, "the reader to match")
        missing = client.wait_ready(1.0, lambda: True, reset=False)
    finally:
        client.close()
    assert missing is not None and "run_episode (the policy node)" in missing, missing
