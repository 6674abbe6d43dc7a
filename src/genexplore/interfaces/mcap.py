"""A trial log as a ROS 2 recording (MCAP), written without a ROS installation.

Foxglove, ``ros2 bag play`` and the other ROS 2 tools open the file directly.  It is written
with ``mcap`` and ``mcap-ros2-support`` (the ``ros`` extra): CDR-encoded messages whose ROS 2
message definitions are embedded below, so the file is self-describing.

Topics (every stamp and log time is the trial's *simulated* time, starting at 0 s):

* ``/map`` (``nav_msgs/msg/OccupancyGrid``): the team's observed map, -1 unknown / 0 free /
  100 occupied, at every step where the log holds a team map (each animation frame when the
  trial recorded frames, otherwise each snapshot plus the final map);
* ``/predicted_map`` (``OccupancyGrid``): the predicted occupancy probability in percent, at
  every prediction step where it changed (the log keeps each step's prediction quantised to
  1/255, see :mod:`genexplore.mission.log`; a log of older code has them only at the
  snapshots);
* ``/generative_entropy`` (``OccupancyGrid``): 0-100 for 0-1 bit, beside each ``/map``;
* ``/robot_<i>/pose`` (``geometry_msgs/msg/PoseStamped``) at every trajectory step, heading
  along the direction of travel (the log keeps positions only);
* ``/robot_<i>/path`` (``nav_msgs/msg/Path``): the path so far, beside each ``/map`` (its
  starting point, turns and current position: the same polyline in a third of the poses);
* ``/tasks`` (``visualization_msgs/msg/MarkerArray``): the open tasks at each snapshot, one
  sphere per task whose colour (blue -> yellow) and size grow with its reward;
* ``/tf`` (``tf2_msgs/msg/TFMessage``): ``map -> robot_<i>`` at every trajectory step, so
  that tools that place things by frame find the robots.

The grids follow docs/conventions.md, which is ROS ``map_server``'s layout: row 0 of ``data``
is the bottom row (smallest y), ``info.origin`` is the world position of the lower-left corner
of cell ``[0, 0]``, frame ``map``.
"""

from __future__ import annotations

import contextlib
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np

from genexplore.core.errors import DataError, InputError

FRAME_ID = "map"
_SEP = "\n" + "=" * 80 + "\n"

# -- ROS 2 message definitions (the public interface texts, comments removed) ---------------
_TIME = "int32 sec\nuint32 nanosec\n"
_HEADER = "builtin_interfaces/Time stamp\nstring frame_id\n"
_POINT = "float64 x\nfloat64 y\nfloat64 z\n"
_QUATERNION = "float64 x 0\nfloat64 y 0\nfloat64 z 0\nfloat64 w 1\n"
_POSE = "Point position\nQuaternion orientation\n"
_VECTOR3 = "float64 x\nfloat64 y\nfloat64 z\n"
_COLOR = "float32 r\nfloat32 g\nfloat32 b\nfloat32 a\n"
_MAP_META = ("builtin_interfaces/Time map_load_time\nfloat32 resolution\nuint32 width\n"
             "uint32 height\ngeometry_msgs/Pose origin\n")
_GRID = "std_msgs/Header header\nMapMetaData info\nint8[] data\n"
_POSE_STAMPED = "std_msgs/Header header\nPose pose\n"
_PATH = "std_msgs/Header header\ngeometry_msgs/PoseStamped[] poses\n"
# visualization_msgs/Marker as in ROS 2 Humble (later distributions add texture fields)
_MARKER = (
    "int32 ARROW=0\nint32 CUBE=1\nint32 SPHERE=2\nint32 CYLINDER=3\nint32 LINE_STRIP=4\n"
    "int32 LINE_LIST=5\nint32 CUBE_LIST=6\nint32 SPHERE_LIST=7\nint32 POINTS=8\n"
    "int32 TEXT_VIEW_FACING=9\nint32 MESH_RESOURCE=10\nint32 TRIANGLE_LIST=11\n"
    "int32 ADD=0\nint32 MODIFY=0\nint32 DELETE=2\nint32 DELETEALL=3\n"
    "std_msgs/Header header\nstring ns\nint32 id\nint32 type\nint32 action\n"
    "geometry_msgs/Pose pose\ngeometry_msgs/Vector3 scale\nstd_msgs/ColorRGBA color\n"
    "builtin_interfaces/Duration lifetime\nbool frame_locked\ngeometry_msgs/Point[] points\n"
    "std_msgs/ColorRGBA[] colors\nstring text\nstring mesh_resource\n"
    "bool mesh_use_embedded_materials\n"
)
_MARKER_ARRAY = "Marker[] markers\n"
_TRANSFORM = "Vector3 translation\nQuaternion rotation\n"
_TRANSFORM_STAMPED = "std_msgs/Header header\nstring child_frame_id\nTransform transform\n"
_TF = "geometry_msgs/TransformStamped[] transforms\n"

_DEFS = {
    "builtin_interfaces/Time": _TIME,
    "builtin_interfaces/Duration": _TIME,
    "std_msgs/Header": _HEADER,
    "std_msgs/ColorRGBA": _COLOR,
    "geometry_msgs/Point": _POINT,
    "geometry_msgs/Quaternion": _QUATERNION,
    "geometry_msgs/Pose": _POSE,
    "geometry_msgs/Vector3": _VECTOR3,
    "geometry_msgs/PoseStamped": _POSE_STAMPED,
    "geometry_msgs/Transform": _TRANSFORM,
    "geometry_msgs/TransformStamped": _TRANSFORM_STAMPED,
    "nav_msgs/MapMetaData": _MAP_META,
    "nav_msgs/OccupancyGrid": _GRID,
    "nav_msgs/Path": _PATH,
    "visualization_msgs/Marker": _MARKER,
    "visualization_msgs/MarkerArray": _MARKER_ARRAY,
    "tf2_msgs/TFMessage": _TF,
}
_DEPS = {
    "std_msgs/Header": ["builtin_interfaces/Time"],
    "geometry_msgs/Pose": ["geometry_msgs/Point", "geometry_msgs/Quaternion"],
    "geometry_msgs/PoseStamped": ["std_msgs/Header", "geometry_msgs/Pose"],
    "geometry_msgs/Transform": ["geometry_msgs/Vector3", "geometry_msgs/Quaternion"],
    "geometry_msgs/TransformStamped": ["std_msgs/Header", "geometry_msgs/Transform"],
    "nav_msgs/MapMetaData": ["builtin_interfaces/Time", "geometry_msgs/Pose"],
    "nav_msgs/OccupancyGrid": ["std_msgs/Header", "nav_msgs/MapMetaData"],
    "nav_msgs/Path": ["std_msgs/Header", "geometry_msgs/PoseStamped"],
    "visualization_msgs/Marker": ["std_msgs/Header", "geometry_msgs/Pose", "geometry_msgs/Vector3",
                                  "std_msgs/ColorRGBA", "builtin_interfaces/Duration"],
    "visualization_msgs/MarkerArray": ["visualization_msgs/Marker"],
    "tf2_msgs/TFMessage": ["geometry_msgs/TransformStamped"],
}


def msgdef(name: str) -> str:
    """The ROS 2 ``msgdef`` text of ``name`` (``pkg/msg/Type``): its definition followed by
    every type it uses, each under a ``MSG: pkg/Type`` line, as rosbag2 and mcap_ros2 expect."""
    short = name.replace("/msg/", "/")
    order: list[str] = []

    def visit(t: str) -> None:
        for dep in _DEPS.get(t, []):
            if dep not in order:
                order.append(dep)
                visit(dep)

    visit(short)
    parts = [_DEFS[short]] + [f"MSG: {dep}\n{_DEFS[dep]}" for dep in order]
    return _SEP.join(parts)


@contextlib.contextmanager
def output_file(out: str | Path, what: str) -> Iterator[Path]:
    """A temporary path beside the output file ``out`` that becomes ``out`` on success
    (:func:`~genexplore.core.fileio.atomic_path`); an operating-system error while writing names
    ``out``, not the temporary file (a user never saw that name), and keeps its type."""
    from genexplore.core.fileio import atomic_path

    if not str(out).strip():
        raise InputError(f"the output file name is empty; name a file to write the {what} to")
    out = Path(out)
    if out.is_dir():
        raise InputError(f"output file {out} is a folder; name a file to write the {what} to")
    try:
        with atomic_path(out) as tmp:
            yield tmp
    except OSError as exc:
        reason = exc.strerror or type(exc).__name__
        raise OSError(exc.errno, f"cannot write the {what} {out}: {reason}") from None


# -- messages ---------------------------------------------------------------------------------
def _stamp(t_s: float) -> dict[str, int]:
    ns = int(round(float(t_s) * 1e9))
    return {"sec": ns // 1_000_000_000, "nanosec": ns % 1_000_000_000}


def _header(t_s: float, frame_id: str = FRAME_ID) -> dict[str, Any]:
    return {"stamp": _stamp(t_s), "frame_id": frame_id}


def _yaw_quaternion(yaw: float) -> dict[str, float]:
    return {"x": 0.0, "y": 0.0, "z": float(np.sin(yaw / 2)), "w": float(np.cos(yaw / 2))}


def team_map_to_ros(cells: np.ndarray) -> np.ndarray:
    """``int8`` ROS occupancy values of a CellState grid: -1 unknown, 0 free, 100 occupied."""
    lut = np.array([-1, 0, 100], dtype=np.int8)
    cells = np.asarray(cells)
    if cells.size and int(cells.max()) > 2:
        raise DataError(f"team map holds cell value {int(cells.max())}; allowed are 0, 1, 2")
    return lut[cells]


def _grid_msg(t_s: float, data: np.ndarray, resolution_m: float, origin_m) -> dict[str, Any]:
    h, w = data.shape
    return {
        "header": _header(t_s),
        "info": {
            "map_load_time": _stamp(t_s),
            "resolution": float(resolution_m),
            "width": int(w),
            "height": int(h),
            "origin": {"position": {"x": float(origin_m[0]), "y": float(origin_m[1]), "z": 0.0},
                       "orientation": _yaw_quaternion(0.0)},
        },
        # row-major with row 0 at the bottom: the log's own layout is ROS's
        "data": np.ascontiguousarray(data, dtype=np.int8).ravel(),
    }


def _encode_grid(encoder, msg: dict[str, Any]) -> bytes:
    """CDR of an ``OccupancyGrid``: mcap_ros2's encoder writes everything but the cells, which
    it would write one Python call per cell (a minute per trial); ``data`` is the message's last
    field, a ``uint32`` length then one byte per cell, so the cells are appended as one block
    (little-endian, as the encoder's CDR_LE header says)."""
    cells: np.ndarray = msg["data"]
    head = encoder({**msg, "data": []})
    if head[:2] != b"\x00\x01" or head[-4:] != b"\x00\x00\x00\x00":  # pragma: no cover
        raise AssertionError("unexpected CDR layout of nav_msgs/OccupancyGrid")
    return head[:-4] + np.uint32(cells.size).astype("<u4").tobytes() + cells.astype(np.int8).tobytes()


def _headings(traj: np.ndarray) -> np.ndarray:
    """``[S, R]`` yaw along the direction of travel; kept while a robot stands still."""
    s, r, _ = traj.shape
    yaw = np.zeros((s, r))
    for i in range(r):
        d = np.diff(traj[:, i].astype(np.float64), axis=0)
        moving = np.hypot(d[:, 0], d[:, 1]) > 1e-6
        last = 0.0
        for k in range(s):
            if k < s - 1 and moving[k]:
                last = float(np.arctan2(d[k, 1], d[k, 0]))
            elif k > 0 and moving[k - 1]:
                last = float(np.arctan2(d[k - 1, 1], d[k - 1, 0]))
            yaw[k, i] = last
    return yaw


def _corners(path: np.ndarray) -> np.ndarray:
    """Indices of the steps where a path starts or turns: the polyline through them is the
    path itself (the straight runs between are dropped, a third of the poses is left)."""
    d = np.diff(path.astype(np.float64), axis=0)
    if len(d) < 2:
        return np.arange(len(path))
    cross = d[:-1, 0] * d[1:, 1] - d[:-1, 1] * d[1:, 0]
    turn = (np.abs(cross) > 1e-6) | ((d[:-1] * d[1:]).sum(axis=1) <= 0)
    return np.concatenate([[0], np.flatnonzero(turn) + 1])


def _reward_colour(v: float) -> dict[str, float]:
    """Blue (low reward) to yellow (high), opaque."""
    v = float(np.clip(v, 0.0, 1.0))
    return {"r": v, "g": 0.4 + 0.5 * v, "b": 1.0 - v, "a": 0.9}


def predicted_percent(quantised: np.ndarray) -> np.ndarray:
    """``int8`` 0-100 occupancy percent of a quantised prediction (0-255 for probability 0-1)."""
    return np.round(np.asarray(quantised, dtype=np.float64) * (100.0 / 255.0)).astype(np.int8)


def map_steps(log) -> list[tuple[float, np.ndarray, np.ndarray]]:
    """``(time_s, team map cells, entropy in bits)`` at every step where the log has a team map:
    each animation frame, or (without frames) each snapshot and the final map."""
    if log.frames is not None:
        f = log.frames
        return [(float(t), f["cells"][k], f["entropy"][k].astype(np.float32) / 255.0)
                for k, t in enumerate(f["time_s"])]
    steps = [(float(s["time_s"]), s["cells"], np.asarray(s["entropy"], dtype=np.float32))
             for s in log.snapshots.values()]
    steps.append((log.duration_s, log.team_map, np.asarray(log.entropy, dtype=np.float32)))
    return steps


def task_rewards(log, snap: dict[str, np.ndarray]) -> np.ndarray:
    """Reward of each task in a snapshot, scaled to [0, 1].

    The log does not store rewards; a snapshot that holds ``task_rewards`` gives them, otherwise
    the generative entropy at the task's cell stands in (it is what the generative reward
    scores)."""
    tasks = np.asarray(snap["tasks_m"], dtype=np.float64).reshape(-1, 2)
    if "task_rewards" in snap:
        r = np.asarray(snap["task_rewards"], dtype=np.float64).reshape(-1)
    else:
        ent = np.asarray(snap["entropy"], dtype=np.float64)
        res, (ox, oy) = log.resolution_m, log.origin_m
        cols = np.clip(((tasks[:, 0] - ox) / res).astype(int), 0, ent.shape[1] - 1)
        rows = np.clip(((tasks[:, 1] - oy) / res).astype(int), 0, ent.shape[0] - 1)
        r = ent[rows, cols]
    top = float(r.max()) if r.size else 0.0
    return r / top if top > 0 else np.zeros_like(r)


def export_mcap(log_or_dir, out: str | Path) -> Path:
    """Write the trial log (a :class:`~genexplore.mission.TrialLog` or its folder) as a ROS 2
    MCAP recording at ``out`` (written atomically); returns ``out``."""
    try:
        from mcap.well_known import MessageEncoding, SchemaEncoding
        from mcap.writer import Writer
        from mcap_ros2._dynamic import serialize_dynamic
    except ImportError:  # pragma: no cover - depends on the installed extras
        raise InputError("MCAP export needs the 'ros' extra: pip install 'genexplore[ros]' "
                         "(mcap, mcap-ros2-support)") from None
    from genexplore.mission.log import TrialLog, validate_log

    log = validate_log(log_or_dir) if isinstance(log_or_dir, TrialLog) else TrialLog.load(log_or_dir)
    out = Path(out)
    res, origin = log.resolution_m, log.origin_m
    traj = np.asarray(log.trajectory_m, dtype=np.float64)
    times = np.asarray(log.trajectory_time_s, dtype=np.float64)
    n_robots = traj.shape[1]
    yaw = _headings(traj)

    def pose(k: int, i: int) -> dict[str, Any]:
        return {"position": {"x": traj[k, i, 0], "y": traj[k, i, 1], "z": 0.0},
                "orientation": _yaw_quaternion(yaw[k, i])}

    stamped = [[{"header": _header(times[k]), "pose": pose(k, i)} for k in range(len(times))]
               for i in range(n_robots)]
    corners = [_corners(traj[:, i]) for i in range(n_robots)]

    # every message, then written in time order (stable: topics keep their order within a time)
    queue: list[tuple[float, int, str, str, dict[str, Any]]] = []

    def put(t_s: float, topic: str, schema: str, msg: dict[str, Any]) -> None:
        queue.append((float(t_s), len(queue), topic, schema, msg))

    grid = "nav_msgs/msg/OccupancyGrid"
    for t, cells, ent in map_steps(log):
        put(t, "/map", grid, _grid_msg(t, team_map_to_ros(cells), res, origin))
        ent_pct = np.round(np.clip(ent, 0.0, 1.0) * 100).astype(np.int8)
        put(t, "/generative_entropy", grid, _grid_msg(t, ent_pct, res, origin))
        last = max(int(np.searchsorted(times, t + 1e-9)) - 1, 0)  # last trajectory step <= t
        for i in range(n_robots):
            ks = corners[i][corners[i] < last].tolist() + [last]
            poses = [stamped[i][k] for k in ks]
            put(t, f"/robot_{i}/path", "nav_msgs/msg/Path", {"header": _header(t), "poses": poses})
    for t, q in zip(*log.prediction_steps()):
        put(t, "/predicted_map", grid, _grid_msg(t, predicted_percent(q), res, origin))
    for snap in log.snapshots.values():
        t = float(snap["time_s"])
        tasks = np.asarray(snap["tasks_m"], dtype=np.float64).reshape(-1, 2)
        markers = [{"header": _header(t), "ns": "tasks", "id": 0, "action": 3}]  # DELETEALL
        for j, ((x, y), r) in enumerate(zip(tasks, task_rewards(log, snap))):
            size = 4 * res * (0.5 + float(r))
            markers.append({
                "header": _header(t), "ns": "tasks", "id": j + 1, "type": 2, "action": 0,
                "pose": {"position": {"x": x, "y": y, "z": 0.0}, "orientation": _yaw_quaternion(0)},
                "scale": {"x": size, "y": size, "z": size}, "color": _reward_colour(r),
                "text": f"reward {float(r):.2f}",
            })
        put(t, "/tasks", "visualization_msgs/msg/MarkerArray", {"markers": markers})
    for k, t in enumerate(times):
        transforms = []
        for i in range(n_robots):
            put(t, f"/robot_{i}/pose", "geometry_msgs/msg/PoseStamped",
                {"header": _header(t), "pose": pose(k, i)})
            p = pose(k, i)
            transforms.append({"header": _header(t), "child_frame_id": f"robot_{i}",
                               "transform": {"translation": p["position"],
                                             "rotation": p["orientation"]}})
        put(t, "/tf", "tf2_msgs/msg/TFMessage", {"transforms": transforms})
    queue.sort(key=lambda m: (m[0], m[1]))

    with output_file(out, "MCAP file") as tmp, open(tmp, "wb") as fh:
        writer = Writer(fh)
        writer.start(profile="ros2", library="genexplore")
        schema_ids, encoders, channels = {}, {}, {}
        for name in sorted({m[3] for m in queue}):
            text = msgdef(name)
            schema_ids[name] = writer.register_schema(name, SchemaEncoding.ROS2, text.encode())
            encoders[name] = serialize_dynamic(name, text)[name]
        seq: dict[str, int] = {}
        for t, _, topic, schema, msg in queue:
            if topic not in channels:
                channels[topic] = writer.register_channel(topic, MessageEncoding.CDR, schema_ids[schema])
            ns = int(round(t * 1e9))
            seq[topic] = seq.get(topic, -1) + 1
            data = (_encode_grid(encoders[schema], msg) if schema == grid
                    else encoders[schema](msg))
            writer.add_message(channels[topic], log_time=ns, data=data, publish_time=ns,
                               sequence=seq[topic])
        writer.add_metadata("genexplore", {
            "origin_m": f"{origin[0]} {origin[1]}", "resolution_m": str(res),
            "n_robots": str(n_robots), "predictor": str(log.meta.get("predictor", "")),
            "reward": str(getattr(log.config, "reward", "")),
            "end_reason": str(log.meta.get("end_reason", "")),
        })
        writer.finish()
    return out


def expected_counts(log) -> dict[str, int]:
    """Messages per topic that :func:`export_mcap` writes for ``log``."""
    n_maps = len(map_steps(log))
    counts = {"/map": n_maps, "/generative_entropy": n_maps, "/tf": len(log.trajectory_time_s)}
    n_predictions = len(log.prediction_steps()[0])
    if n_predictions:
        counts["/predicted_map"] = n_predictions
    if log.snapshots:
        counts["/tasks"] = len(log.snapshots)
    for i in range(log.trajectory_m.shape[1]):
        counts[f"/robot_{i}/pose"] = len(log.trajectory_time_s)
        counts[f"/robot_{i}/path"] = n_maps
    return counts
