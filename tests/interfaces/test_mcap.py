"""MCAP export: read back with mcap's reader and the ROS 2 decoder, every message decodes, the
counts match the trial log, and a decoded /map is the log's team map cell for cell."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

pytest.importorskip("mcap_ros2", reason="needs the ros extra (mcap, mcap-ros2-support)")

from mcap.reader import make_reader  # noqa: E402
from mcap_ros2.decoder import DecoderFactory  # noqa: E402

from genexplore.interfaces.mcap import expected_counts, export_mcap, msgdef  # noqa: E402
from tests.helpers.missions import tiny_trial  # noqa: E402


@pytest.fixture(scope="module")
def log():
    log = tiny_trial()
    assert log.frames is not None and log.snapshots  # what the tests below rely on
    # an off-origin map frame, so that a wrong origin or axis order shows
    log.meta = {**log.meta, "origin_m": [-3.5, 12.0]}
    return log


def read_all(path):
    """(topic -> [decoded message], topic -> schema name); decodes every message."""
    msgs, schemas = {}, {}
    with open(path, "rb") as fh:
        reader = make_reader(fh, decoder_factories=[DecoderFactory()])
        assert reader.get_header().profile == "ros2"
        for schema, channel, message, decoded in reader.iter_decoded_messages(log_time_order=True):
            assert channel.message_encoding == "cdr"
            msgs.setdefault(channel.topic, []).append((message.log_time, decoded))
            schemas[channel.topic] = schema.name
    return msgs, schemas


def test_every_message_decodes_and_counts_match(log, tmp_path):
    path = export_mcap(log, tmp_path / "trial.mcap")
    msgs, schemas = read_all(path)
    assert {t: len(m) for t, m in msgs.items()} == expected_counts(log)
    n_robots = log.trajectory_m.shape[1]
    assert len(msgs["/map"]) == len(log.frames["time_s"])  # one per animation frame
    assert len(msgs["/robot_0/pose"]) == len(log.trajectory_time_s)
    assert len(msgs["/tasks"]) == len(log.snapshots)
    # a prediction for every step where it changed, not only the snapshots'
    assert [t for t, _ in msgs["/predicted_map"]] == [round(t * 1e9) for t in log.predictions["time_s"]]
    assert len(msgs["/predicted_map"]) > len(log.snapshots)
    assert schemas["/map"] == schemas["/predicted_map"] == "nav_msgs/msg/OccupancyGrid"
    assert schemas["/robot_0/pose"] == "geometry_msgs/msg/PoseStamped"
    assert schemas["/robot_0/path"] == "nav_msgs/msg/Path"
    assert schemas["/tasks"] == "visualization_msgs/msg/MarkerArray"
    assert schemas["/tf"] == "tf2_msgs/msg/TFMessage"
    assert {f"/robot_{i}/pose" for i in range(n_robots)} <= set(msgs)

    # poses and tf: simulated time stamps and the logged positions
    for k, (log_time, pose) in enumerate(msgs["/robot_1/pose"]):
        t = log.trajectory_time_s[k]
        assert log_time == round(t * 1e9)
        assert pose.header.stamp.sec + pose.header.stamp.nanosec * 1e-9 == pytest.approx(t)
        assert pose.header.frame_id == "map"
        assert (pose.pose.position.x, pose.pose.position.y) == pytest.approx(tuple(log.trajectory_m[k, 1]))
    tf = msgs["/tf"][-1][1]
    assert [tr.child_frame_id for tr in tf.transforms] == [f"robot_{i}" for i in range(n_robots)]
    assert tf.transforms[0].transform.translation.x == pytest.approx(float(log.trajectory_m[-1, 0, 0]))

    # the last path ends where the robot is, and passes through every logged position
    path_msg = msgs["/robot_0/path"][-1][1]
    pts = np.array([(p.pose.position.x, p.pose.position.y) for p in path_msg.poses])
    assert pts[-1] == pytest.approx(log.trajectory_m[-1, 0])
    last_t = float(log.frames["time_s"][-1])
    for xy in log.trajectory_m[log.trajectory_time_s <= last_t + 1e-9, 0]:
        seg_a, seg_b = pts[:-1], pts[1:]
        d = seg_b - seg_a
        u = np.clip(((xy - seg_a) * d).sum(1) / np.maximum((d * d).sum(1), 1e-12), 0, 1)
        assert np.min(np.hypot(*(seg_a + u[:, None] * d - xy).T)) < 1e-4

    # tasks: one sphere per logged task (after a DELETEALL), bigger for a larger reward
    snap = list(log.snapshots.values())[0]
    markers = msgs["/tasks"][0][1].markers
    assert markers[0].action == 3 and len(markers) == 1 + len(snap["tasks_m"])
    assert np.allclose([(m.pose.position.x, m.pose.position.y) for m in markers[1:]], snap["tasks_m"])


def test_decoded_map_is_the_team_map_cell_for_cell(log, tmp_path):
    msgs, _ = read_all(export_mcap(log, tmp_path / "trial.mcap"))
    k = len(log.frames["time_s"]) // 2
    log_time, grid = msgs["/map"][k]
    assert log_time == round(float(log.frames["time_s"][k]) * 1e9)
    cells = log.frames["cells"][k]
    h, w = cells.shape
    assert (grid.info.height, grid.info.width) == (h, w)
    assert grid.info.resolution == pytest.approx(log.resolution_m)
    assert (grid.info.origin.position.x, grid.info.origin.position.y) == (-3.5, 12.0)
    assert grid.info.origin.orientation.w == 1.0 and grid.header.frame_id == "map"
    data = np.asarray(grid.data, dtype=np.int16).reshape(h, w)  # row 0 = bottom row (smallest y)
    expected = np.select([cells == 0, cells == 1, cells == 2], [-1, 0, 100])
    assert np.array_equal(data, expected)
    assert set(np.unique(data)) <= {-1, 0, 100} and (data == 100).any() and (data == -1).any()
    # entropy in percent of a bit, prediction in percent
    ent = np.asarray(msgs["/generative_entropy"][k][1].data, dtype=np.int16).reshape(h, w)
    assert np.array_equal(ent, np.round(log.frames["entropy"][k] / 255.0 * 100))
    for (_, msg), q in zip(msgs["/predicted_map"], log.predictions["maps"]):
        pred = np.asarray(msg.data, dtype=np.int16).reshape(h, w)
        assert np.array_equal(pred, np.round(q / 255 * 100))
    snap = list(log.snapshots.values())[-1]  # quantised to 1/255: its percent is off by <= 1
    k = int(np.searchsorted(log.predictions["time_s"], float(snap["time_s"]) + 1e-9)) - 1
    pred = np.asarray(msgs["/predicted_map"][k][1].data, dtype=np.int16).reshape(h, w)
    assert np.abs(pred - np.clip(snap["prediction"], 0, 1) * 100).max() <= 0.5 + 100 / 255 / 2


def test_log_without_frames_uses_snapshots_and_final_map(log, tmp_path):
    bare = dataclasses.replace(log, frames=None)
    msgs, _ = read_all(export_mcap(bare, tmp_path / "bare.mcap"))
    assert {t: len(m) for t, m in msgs.items()} == expected_counts(bare)
    assert len(msgs["/map"]) == len(log.snapshots) + 1
    final = msgs["/map"][-1][1]
    data = np.asarray(final.data).reshape(final.info.height, final.info.width)
    assert np.array_equal(data, np.array([-1, 0, 100])[log.team_map])
    assert msgs["/map"][-1][0] == round(log.duration_s * 1e9)


def test_msgdef_lists_each_dependency_once():
    text = msgdef("visualization_msgs/msg/MarkerArray")
    assert text.startswith("Marker[] markers\n")
    for dep in ("visualization_msgs/Marker", "std_msgs/Header", "geometry_msgs/Pose",
                "builtin_interfaces/Time", "std_msgs/ColorRGBA"):
        assert text.count(f"MSG: {dep}\n") == 1
