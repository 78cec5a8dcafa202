"""Run records: a short sim run with ``--record`` is read back by the plot command and by an
independent reader (the ``mcap`` library with its ROS 2 decoder, which parses the message
definitions embedded in the file as Foxglove does), and the counts match what was published:

* the package's own topics are recorded as their ``origami_arm_vs_msgs/msg/*`` types with full
  definitions: the independent reader decodes them field by field (header stamp, s, kappa, ...)
  to the same values our reader gives;

* a probe topic published by this test (reliable, after the recorder has subscribed): the record
  must hold exactly the published messages, in order;
* the graph's reliable, stamped topics (reference, controller_state, tendons/state): a separate
  observer that subscribed before the graph started receives them too; the recorded sequence must
  be a gap-free, duplicate-free run of the observed one (their payloads carry stamps, so equal
  bytes mean the same message).
Bounded in time; leaves no process behind."""
import pathlib
import shutil
import subprocess
import sys

import pytest


from rosgraph import Observer, claim_domain, ros_env, start_launcher, stop_group  # noqa: E402

pytestmark = pytest.mark.ros

ROOT = pathlib.Path(__file__).resolve().parents[1]
DOMAIN = claim_domain()
PROBE_COUNT = 60
RUN_S = 18.0
STAMPED = ("/reference", "/controller_state", "/tendons/state")


def _align(recorded, observed):
    """Length of the common run, after checking that ``recorded`` is a contiguous run of
    ``observed`` (or the other way round, whichever subscriber matched first), up to the ends."""
    if recorded and recorded[0] in observed:
        a, b = recorded, observed[observed.index(recorded[0]):]
    elif observed and observed[0] in recorded:
        a, b = recorded[recorded.index(observed[0]):], observed
    else:
        raise AssertionError("no message in common")
    n = min(len(a), len(b))
    assert a[:n] == b[:n], "recorded and observed sequences differ (a gap, a duplicate or a reorder)"
    return n, len(a) - n, len(b) - n


@pytest.fixture(scope="module")
def recorded(tmp_path_factory):
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
    from std_msgs.msg import UInt32

    tmp = tmp_path_factory.mktemp("record")
    params = tmp / "params_under_test.yaml"
    shutil.copy(ROOT / "config" / "params.yaml", params)
    bag = tmp / "bag"
    obs = Observer(DOMAIN, "record_observer")
    node = obs.node
    keep = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1000, reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.VOLATILE)
    seen = {t: [] for t in STAMPED}
    from sensor_msgs.msg import JointState
    from origami_arm_vs_msgs.msg import ControllerState, Reference
    types = {"/reference": Reference, "/controller_state": ControllerState, "/tendons/state": JointState}
    for topic in STAMPED:
        node.create_subscription(types[topic], topic, lambda data, t=topic: seen[t].append(bytes(data)), keep, raw=True)
    probe = node.create_publisher(UInt32, "record_probe", QoSProfile(
        history=HistoryPolicy.KEEP_ALL, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.VOLATILE))
    log = open(tmp / "launch.log", "w")
    proc = start_launcher("sim", DOMAIN, log, "--params", str(params), "--goal", "726,450,112", "--record", str(bag),
                          "--record-images", "30")
    published = 0
    try:
        # The recorder subscribes to the probe once it sees its publisher in the graph.
        obs.spin_for(30, lambda: probe.get_subscription_count() > 0, proc, tmp / "launch.log")
        assert probe.get_subscription_count() > 0, "the recorder never subscribed to the probe topic"
        obs.spin_for(1.0)
        for i in range(PROBE_COUNT):
            probe.publish(UInt32(data=i))
            published += 1
            obs.spin_for(0.02)
        from rclpy.duration import Duration
        assert probe.wait_for_all_acked(Duration(seconds=5))
        obs.spin_for(RUN_S, alive=proc, log=tmp / "launch.log")
    finally:
        stop_group(proc)
        log.close()
        obs.spin_for(1.0)     # what was already delivered to the observer
        obs.close()
    return {"bag": bag, "seen": seen, "published": published, "log": (tmp / "launch.log").read_text(), "tmp": tmp}


def test_the_record_holds_exactly_what_was_published_on_the_probe(recorded):
    from origami_arm_vs.runtime.record import read_record, topic_counts

    counts = topic_counts(recorded["bag"])
    assert counts.get("/record_probe") == recorded["published"] == PROBE_COUNT, recorded["log"][-3000:]
    values = [m.msg.data for m in read_record(recorded["bag"], ["/record_probe"])]
    assert values == list(range(PROBE_COUNT))
    assert "recorded " in recorded["log"], "the recorder did not report its counts on exit"


def test_reliable_graph_topics_match_an_independent_subscriber(recorded):
    from origami_arm_vs.runtime.record import read_record

    for topic in STAMPED:
        rec = [m.raw for m in read_record(recorded["bag"], [topic])]
        observed = recorded["seen"][topic]
        assert len(rec) > 20 and len(observed) > 20, (topic, len(rec), len(observed))
        common, rec_tail, obs_tail = _align(rec, observed)
        # Both subscribers saw every message of the common run; at the end at most what was in
        # flight when the publishers were stopped may reach one and not the other.
        assert rec_tail <= 2 and obs_tail <= 2, (topic, common, rec_tail, obs_tail)
        assert common >= 0.9 * min(len(rec), len(observed)), (topic, common, len(rec), len(observed))


def test_package_types_standard_types_and_no_raw_images_by_default_decimation(recorded):
    from origami_arm_vs.runtime.record import package_message, read_record, topic_counts

    counts = topic_counts(recorded["bag"])
    for topic in ("/features", "/reference", "/arcs", "/desired_shape", "/tendons/command", "/tendons/state",
                  "/controller_state", "/camera/camera_info"):
        assert counts.get(topic, 0) > 0, (topic, counts)
    # Images were asked for every 30th frame: some, far fewer than the camera_info messages.
    assert 0 < counts["/camera/image_raw"] <= counts["/camera/camera_info"] // 30 + 2
    topics = ["/features", "/reference", "/desired_shape", "/controller_state", "/arcs", "/markers"]
    names = {package_message(m.msgtype, m.msg)[0] for m in read_record(recorded["bag"], topics)}
    assert names == {"Features", "Reference", "DesiredShape", "ControllerState", "ModuleArcs", "MarkerPoses"}
    meta = (recorded["bag"] / "metadata.yaml").read_text()
    assert "storage_identifier: mcap" in meta and "origami_arm_vs_msgs/msg/Features" in meta
    # tendons/command stays the standard forward-command type
    assert "std_msgs/msg/Float64MultiArray" in meta


def test_an_independent_mcap_reader_decodes_every_message(recorded):
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    from origami_arm_vs.runtime.record import read_record, topic_counts

    files = list(recorded["bag"].glob("*.mcap"))
    assert len(files) == 1
    counts, probe, features, schemas = {}, [], [], {}
    with open(files[0], "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        for schema, channel, message, decoded in reader.iter_decoded_messages():
            counts[channel.topic] = counts.get(channel.topic, 0) + 1
            schemas[channel.topic] = schema.name
            if channel.topic == "/record_probe":
                probe.append(decoded.data)
            if channel.topic == "/features":
                features.append((decoded.header.stamp.sec, decoded.header.stamp.nanosec, decoded.header.frame_id,
                                 decoded.active, decoded.s, decoded.kappa, decoded.frames))
            assert schema.encoding == "ros2msg" and channel.message_encoding == "cdr"
    # (a topic that was subscribed to but never published on has a channel and no messages)
    assert counts == {t: n for t, n in topic_counts(recorded["bag"]).items() if n}
    assert probe == list(range(PROBE_COUNT))
    for topic, name in (("/features", "Features"), ("/reference", "Reference"), ("/desired_shape", "DesiredShape"),
                        ("/controller_state", "ControllerState"), ("/markers", "MarkerPoses"), ("/arcs", "ModuleArcs")):
        assert schemas[topic] == f"origami_arm_vs_msgs/msg/{name}", (topic, schemas[topic])
    # Field by field, the independent decoder agrees with ours (rosbags from the stored definitions).
    ours = [(m.msg.header.stamp.sec, m.msg.header.stamp.nanosec, m.msg.header.frame_id, m.msg.active, m.msg.s,
             m.msg.kappa, m.msg.frames) for m in read_record(recorded["bag"], ["/features"])]
    assert len(features) > 20 and features == ours
    assert all(f[2] == "camera_color_optical_frame" and f[4] > 0 and f[6] >= 1 for f in features), features[:3]


def test_plot_command_draws_the_figures_from_the_record(recorded):
    out = recorded["tmp"] / "plots"
    p = subprocess.run([sys.executable, "-m", "origami_arm_vs.evaluation.record_plot", str(recorded["bag"]),
                        "--out", str(out)],
                       cwd=ROOT, env=ros_env(DOMAIN), capture_output=True, text=True, timeout=120)
    assert p.returncode == 0, p.stderr
    for name in ("features_module1.png", "final_shape.png", "commands.png"):
        assert (out / name).stat().st_size > 5000, name
    assert f"/record_probe: {PROBE_COUNT} messages" in p.stdout
    bad = subprocess.run([sys.executable, "-m", "origami_arm_vs.evaluation.record_plot", str(recorded["tmp"])],
                         cwd=ROOT, env=ros_env(DOMAIN), capture_output=True, text=True, timeout=60)
    assert bad.returncode == 2 and "not a rosbag2 directory" in bad.stderr
