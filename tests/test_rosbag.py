"""ROS 2 bags: export/read round trips (sqlite3 and mcap), a Stretch-style recording, bad input."""

from __future__ import annotations

import os
import subprocess
import sys
from collections import Counter
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("rosbags")

from rosbags.rosbag2 import StoragePlugin, Writer
from rosbags.typesys import Stores, get_typestore

from tmm_prob.errors import FormatError, ValidationError
from tmm_prob.io.rosbag import (
    BagTopics,
    bag_summary,
    export_bag,
    export_episode_bag,
    pose_cov_from_ros,
    pose_cov_to_ros,
    read_bag,
    read_person_poses,
)
from tmm_prob.observation import Frame
from tmm_prob.world.geometry import CameraIntrinsics, camera_pose, invert_pose, make_pose, rotation_z

TS = get_typestore(Stores.ROS2_HUMBLE)


def _random_cov(rng: np.random.Generator, n: int = 6) -> np.ndarray:
    A = rng.normal(size=(n, n)) * 0.05
    return A @ A.T + 1e-4 * np.eye(n)


def _random_pose(rng: np.random.Generator) -> np.ndarray:
    q = rng.normal(size=4)
    q /= np.linalg.norm(q)
    x, y, z, w = q
    R = np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                  [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                  [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])
    return make_pose(R, rng.uniform(-3, 3, size=3))


@pytest.fixture(scope="module")
def episode():
    """A short rendered episode whose frames carry full (non-diagonal) pose covariances."""
    from tmm_prob.sim import simulate

    ep = simulate("ParentsAreOut", seed=0, duration_s=1.0, rate_hz=5.0, render=True)
    rng = np.random.default_rng(7)
    steps = [replace(s, robot_frame=replace(s.robot_frame, pose_cov=_random_cov(rng))) for s in ep.steps]
    return replace(ep, steps=steps)


# ---------------------------------------------------------------------------------------------------------
# Round trip


@pytest.mark.parametrize("storage", ["sqlite3", "mcap"])
def test_round_trip_reproduces_every_frame(tmp_path, episode, storage):
    path = export_episode_bag(episode, tmp_path / "bag", storage=storage)
    assert path == tmp_path / "bag" and (path / "metadata.yaml").is_file()
    stats = Counter()
    frames = list(read_bag(path, stats=stats))
    originals = [s.robot_frame for s in episode.steps]
    assert len(frames) == len(originals) == 5
    assert stats["frames"] == 5 and stats["skipped_no_pose"] == 0 and stats["skipped_unsynced"] == 0
    for o, f in zip(originals, frames):
        assert isinstance(f, Frame) and f.agent == "robot"
        assert abs(f.t - o.t) < 1e-9  # the bag's resolution is 1 ns
        assert f.camera == o.camera
        np.testing.assert_allclose(f.T_world_cam, o.T_world_cam, rtol=0, atol=1e-12)
        assert not np.allclose(o.pose_cov, np.diag(np.diag(o.pose_cov)))  # a full covariance went through
        np.testing.assert_allclose(f.pose_cov, o.pose_cov, rtol=0, atol=1e-9)
        assert f.depth.dtype == np.float32 and np.array_equal(f.depth, o.depth)
        assert f.rgb.dtype == np.uint8 and np.array_equal(f.rgb, o.rgb)
        assert f.instance.dtype == np.int32 and np.array_equal(f.instance, o.instance)
        assert f.instance_labels == dict(o.instance_labels)
        assert np.array_equal(f.person_keypoints, o.person_keypoints)
        np.testing.assert_allclose(f.T_world_cam_true, o.T_world_cam_true, rtol=0, atol=1e-12)
    persons = read_person_poses(path)
    assert persons.shape == (5, 4)
    for row, s in zip(persons, episode.steps):
        p = s.person_pose
        yaw = np.arctan2(np.sin(p.yaw + p.head_yaw), np.cos(p.yaw + p.head_yaw))
        np.testing.assert_allclose(row, [s.t, p.x, p.y, yaw], atol=1e-9)
    info = bag_summary(path)
    assert info["storage"] == storage and info["message_count"] > 0
    assert info["topics"]["/camera/aligned_depth_to_color/image_raw"] == {"type": "sensor_msgs/msg/Image",
                                                                         "count": 5}
    assert info["topics"]["/tmm_prob/camera_pose"]["type"] == "geometry_msgs/msg/PoseWithCovarianceStamped"
    assert info["duration_s"] == pytest.approx(episode.steps[-1].t - episode.steps[0].t, abs=1e-9)


def test_round_trip_through_tf_only(tmp_path, episode):
    """Without the covariance topic the pose comes from the exported tf, with the configured sigmas."""
    frames = [s.robot_frame for s in episode.steps]
    path = export_bag(frames, tmp_path / "bag", topics=BagTopics(camera_pose_topic=None))
    assert "/tmm_prob/camera_pose" not in bag_summary(path)["topics"]
    stats = Counter()
    out = list(read_bag(path, BagTopics(pose_sigma_m=0.1, pose_sigma_rad=0.02), stats=stats))
    assert stats["pose_source_tf"] == 1 and len(out) == len(frames)
    for o, f in zip(frames, out):
        np.testing.assert_allclose(f.T_world_cam, o.T_world_cam, atol=1e-12)
        np.testing.assert_allclose(f.pose_cov, np.diag([0.02 ** 2] * 3 + [0.1 ** 2] * 3))
    assert all(f.pose_cov is None for f in read_bag(path))


def test_covariance_conversion_is_first_order_exact_and_invertible():
    """Reference: GTSAM's own retraction. Perturbing the pose by ξ in the body frame moves the position by
    J[:3] ξ in the parent's axes and rotates it by J[3:] ξ about the parent's fixed axes."""
    gtsam = pytest.importorskip("gtsam")
    rng = np.random.default_rng(3)
    T = _random_pose(rng)
    C = _random_cov(rng)
    C_ros = pose_cov_to_ros(C, T)
    np.testing.assert_allclose(pose_cov_from_ros(C_ros, T), C, rtol=0, atol=1e-15)
    # the linear map behind the conversion, probed column by column with GTSAM
    eps = 1e-7
    J = np.zeros((6, 6))
    P = gtsam.Pose3(T)
    for i in range(6):
        xi = np.zeros(6)
        xi[i] = eps
        T2 = P.retract(xi).matrix()
        dp = T2[:3, 3] - T[:3, 3]
        dth = gtsam.Rot3.Logmap(gtsam.Rot3(T2[:3, :3] @ T[:3, :3].T))
        J[:, i] = np.concatenate([dp, dth]) / eps
    np.testing.assert_allclose(C_ros, J @ C @ J.T, rtol=1e-5, atol=1e-9)


# ---------------------------------------------------------------------------------------------------------
# A bag recorded like a Stretch: bgr8 colour, 16UC1 millimetre depth, pose only through tf


def _header(ns: int, frame_id: str):
    return TS.types["std_msgs/msg/Header"](
        stamp=TS.types["builtin_interfaces/msg/Time"](sec=ns // 10**9, nanosec=ns % 10**9), frame_id=frame_id)


def _image(ns, frame_id, arr, encoding):
    arr = np.ascontiguousarray(arr)
    data = np.frombuffer(arr.tobytes(), np.uint8)
    return TS.types["sensor_msgs/msg/Image"](header=_header(ns, frame_id), height=arr.shape[0],
                                              width=arr.shape[1], encoding=encoding, is_bigendian=0,
                                              step=data.size // arr.shape[0], data=data)


def _quat(R):
    from tmm_prob.io.rosbag import _quat_from_matrix

    return _quat_from_matrix(R)


def _transform(ns, parent, child, T):
    q = _quat(T[:3, :3])
    tr = TS.types["geometry_msgs/msg/Transform"](
        translation=TS.types["geometry_msgs/msg/Vector3"](x=T[0, 3], y=T[1, 3], z=T[2, 3]),
        rotation=TS.types["geometry_msgs/msg/Quaternion"](x=q[0], y=q[1], z=q[2], w=q[3]))
    return TS.types["geometry_msgs/msg/TransformStamped"](header=_header(ns, parent), child_frame_id=child,
                                                          transform=tr)


def _pose_msg(T):
    q = _quat(T[:3, :3])
    return TS.types["geometry_msgs/msg/Pose"](
        position=TS.types["geometry_msgs/msg/Point"](x=T[0, 3], y=T[1, 3], z=T[2, 3]),
        orientation=TS.types["geometry_msgs/msg/Quaternion"](x=q[0], y=q[1], z=q[2], w=q[3]))


def _camera_info(ns, cam):
    k = np.array([cam.fx, 0, cam.cx - 0.5, 0, cam.fy, cam.cy - 0.5, 0, 0, 1.0])
    p = np.array([cam.fx, 0, cam.cx - 0.5, 0, 0, cam.fy, cam.cy - 0.5, 0, 0, 0, 1.0, 0])
    roi = TS.types["sensor_msgs/msg/RegionOfInterest"](x_offset=0, y_offset=0, height=0, width=0, do_rectify=False)
    return TS.types["sensor_msgs/msg/CameraInfo"](header=_header(ns, "camera_color_optical_frame"),
                                                   height=cam.height, width=cam.width, distortion_model="plumb_bob",
                                                   d=np.zeros(5), k=k, r=np.eye(3).reshape(-1), p=p, binning_x=0,
                                                   binning_y=0, roi=roi)


def _write(path: Path, messages, storage=StoragePlugin.SQLITE3):
    """messages: iterable of (topic, msgtype, log ns, msg)."""
    with Writer(path, version=8, storage_plugin=storage) as w:
        conns = {}
        for topic, typ, ns, msg in messages:
            if topic not in conns:
                conns[topic] = w.add_connection(topic, typ, typestore=TS)
            w.write(conns[topic], ns, TS.serialize_cdr(msg, typ))
    return path


T_BASE_CAM = camera_pose([0.05, 0.0, 1.3], yaw=0.1, pitch=-0.4)  # head camera on the mast, tilted down
CAM = CameraIntrinsics.from_fov(64, 48, 69.0)
T0 = 1_700_000_000 * 10**9  # a wall-clock ROS time, as on a robot


def _stretch_scene(n: int = 8):
    """n frames at 10 Hz: (stamp ns, T_map_base, rgb, depth mm)."""
    rng = np.random.default_rng(11)
    out = []
    for k in range(n):
        T_mb = make_pose(rotation_z(0.2 + 0.05 * k), [1.0 + 0.1 * k, 2.0 - 0.05 * k, 0.0])
        rgb = rng.integers(0, 256, size=(CAM.height, CAM.width, 3), dtype=np.uint8)
        mm = rng.integers(300, 6000, size=(CAM.height, CAM.width)).astype(np.uint16)
        mm[rng.random(mm.shape) < 0.1] = 0
        out.append((T0 + k * 100_000_000, T_mb, rgb, mm))
    return out


def _stretch_messages(scene, *, depth_encoding="16UC1", drop_tf=(), unsynced=(), bracket=(), amcl=False):
    M = []
    static = TS.types["tf2_msgs/msg/TFMessage"](transforms=[_transform(T0, "base_link", "camera_color_optical_frame",
                                                                       T_BASE_CAM)])
    M.append(("/tf_static", "tf2_msgs/msg/TFMessage", T0, static))
    rng = np.random.default_rng(5)
    for k, (ns, T_mb, rgb, mm) in enumerate(scene):
        log = ns + 3_000_000  # received 3 ms later
        M.append(("/camera/color/camera_info", "sensor_msgs/msg/CameraInfo", log, _camera_info(ns, CAM)))
        rgb_ns = ns + (50_000_000 if k in unsynced else 4_000_000)  # colour stamped 4 ms after the depth
        M.append(("/camera/color/image_raw", "sensor_msgs/msg/Image", log,
                  _image(rgb_ns, "camera_color_optical_frame", rgb[:, :, ::-1], "bgr8")))
        M.append(("/camera/aligned_depth_to_color/image_raw", "sensor_msgs/msg/Image", log,
                  _image(ns, "camera_color_optical_frame", mm, depth_encoding)))
        if k in bracket:  # two samples 30 ms either side, whose interpolation is T_mb exactly
            for sign in (-1, 1):
                T_s = T_mb @ make_pose(rotation_z(sign * 0.03), [sign * 0.02, sign * 0.01, 0.0])
                M.append(("/tf", "tf2_msgs/msg/TFMessage", log + sign * 30_000_000,
                          TS.types["tf2_msgs/msg/TFMessage"](
                              transforms=[_transform(ns + sign * 30_000_000, "map", "base_link", T_s)])))
        elif k not in drop_tf:
            M.append(("/tf", "tf2_msgs/msg/TFMessage", log,
                      TS.types["tf2_msgs/msg/TFMessage"](transforms=[_transform(ns, "map", "base_link", T_mb)])))
        if amcl:
            cov = rng.normal(size=(6, 6)) * 0.05
            cov = cov @ cov.T + 1e-4 * np.eye(6)
            pwc = TS.types["geometry_msgs/msg/PoseWithCovariance"](pose=_pose_msg(T_mb), covariance=cov.reshape(-1))
            M.append(("/amcl_pose", "geometry_msgs/msg/PoseWithCovarianceStamped", log,
                      TS.types["geometry_msgs/msg/PoseWithCovarianceStamped"](header=_header(ns, "map"), pose=pwc)))
    M.sort(key=lambda m: m[2])
    return M


@pytest.mark.parametrize("storage", [StoragePlugin.SQLITE3, StoragePlugin.MCAP])
def test_stretch_style_bag(tmp_path, storage):
    scene = _stretch_scene()
    path = _write(tmp_path / "stretch", _stretch_messages(scene, drop_tf=(2,), unsynced=(5,), bracket=(6,)), storage)
    stats = Counter()
    frames = list(read_bag(path, BagTopics(pose_tolerance_s=0.05), stats=stats))
    assert stats["skipped_no_pose"] == 1 and stats["skipped_unsynced"] == 1
    assert stats["depth_messages"] == 8 and stats["frames"] == 6 and stats["pose_source_tf"] == 1
    kept = [s for k, s in enumerate(scene) if k not in (2, 5)]
    assert len(frames) == len(kept)
    for (ns, T_mb, rgb, mm), f in zip(kept, frames):
        assert f.t == ns / 10**9
        assert f.camera == CAM
        assert f.depth.dtype == np.float32
        np.testing.assert_array_equal(f.depth, mm.astype(np.float32) / np.float32(1000))
        assert np.all(f.depth[mm == 0] == 0) and np.max(np.abs(f.depth - mm / 1000.0)) < 1e-6
        np.testing.assert_array_equal(f.rgb, rgb)
        np.testing.assert_allclose(f.T_world_cam, T_mb @ T_BASE_CAM, atol=1e-9)
        assert f.pose_cov is None and f.instance is None and f.person_keypoints is None
    # with the default pose tolerance (0.1 s) the dropped frame's pose is interpolated from its neighbours
    frames = list(read_bag(path, stats=(stats := Counter())))
    assert stats["skipped_no_pose"] == 0 and len(frames) == 7


def test_pose_topic_of_the_base_with_covariance(tmp_path):
    """An AMCL-style pose of base_link: composed with tf to the camera, covariance moved to the camera
    with GTSAM's adjoint (reference: gtsam.Pose3.AdjointMap)."""
    gtsam = pytest.importorskip("gtsam")
    scene = _stretch_scene(4)
    messages = _stretch_messages(scene, amcl=True)
    path = _write(tmp_path / "amcl", messages)
    covs = [np.asarray(m[3].pose.covariance).reshape(6, 6) for m in messages if m[0] == "/amcl_pose"]
    topics = BagTopics(pose_topic="/amcl_pose", pose_frame="base_link")
    frames = list(read_bag(path, topics))
    assert len(frames) == 4
    Ad = gtsam.Pose3(invert_pose(T_BASE_CAM)).AdjointMap()
    for (ns, T_mb, _, _), C_ros, f in zip(scene, covs, frames):
        np.testing.assert_allclose(f.T_world_cam, T_mb @ T_BASE_CAM, atol=1e-9)
        C_base = pose_cov_from_ros(C_ros, T_mb)
        np.testing.assert_allclose(f.pose_cov, Ad @ C_base @ Ad.T, atol=1e-12)
    # the pose topic, when asked for, must be there
    with pytest.raises(FormatError, match=r"pose topic '/odom'.*its topics: .*/amcl_pose"):
        read_bag(path, BagTopics(pose_topic="/odom"))


def test_compressed_colour(tmp_path):
    import cv2

    scene = _stretch_scene(3)
    messages = []
    for topic, typ, log, msg in _stretch_messages(scene):
        if topic == "/camera/color/image_raw":
            bgr = np.asarray(msg.data).reshape(msg.height, msg.width, 3)
            ok, png = cv2.imencode(".png", bgr)
            assert ok
            msg = TS.types["sensor_msgs/msg/CompressedImage"](header=msg.header, format="bgr8; png compressed bgr8",
                                                               data=png.reshape(-1))
            topic, typ = "/camera/color/image_raw/compressed", "sensor_msgs/msg/CompressedImage"
        messages.append((topic, typ, log, msg))
    path = _write(tmp_path / "compressed", messages)
    frames = list(read_bag(path, BagTopics(rgb_topic="/camera/color/image_raw/compressed")))
    assert len(frames) == 3
    for (_, _, rgb, _), f in zip(scene, frames):
        np.testing.assert_array_equal(f.rgb, rgb)  # PNG is lossless


# ---------------------------------------------------------------------------------------------------------
# Bad input


def test_missing_topics_are_named(tmp_path):
    scene = _stretch_scene(2)
    msgs = [m for m in _stretch_messages(scene) if m[0] != "/camera/color/camera_info"]
    path = _write(tmp_path / "noinfo", msgs)
    with pytest.raises(FormatError, match=r"camera info topic '/camera/color/camera_info'.*its topics: .*/tf_static"):
        read_bag(path)
    msgs = [m for m in _stretch_messages(scene) if m[0] not in ("/tf", "/tf_static")]
    path = _write(tmp_path / "notf", msgs)
    with pytest.raises(FormatError, match=r"no pose source.*'/tf'"):
        read_bag(path)
    with pytest.raises(FormatError, match=r"depth topic '/depth'"):
        read_bag(path, BagTopics(depth_topic="/depth"))
    # tf that never links the map to the camera is a whole-bag problem
    path = _write(tmp_path / "unlinked", _stretch_messages(scene))
    with pytest.raises(FormatError, match=r"tf never links 'map' to 'head_cam'.*base_link"):
        read_bag(path, BagTopics(camera_frame="head_cam"))


def test_unsupported_encoding_is_a_format_error(tmp_path):
    scene = _stretch_scene(2)
    path = _write(tmp_path / "mono8", _stretch_messages(
        [(ns, T, rgb, (mm // 30).astype(np.uint8)) for ns, T, rgb, mm in scene], depth_encoding="mono8"))
    with pytest.raises(FormatError, match=r"/camera/aligned_depth_to_color/image_raw: unsupported depth image "
                                          r"encoding 'mono8'"):
        read_bag(path)


def test_undecodable_message_is_a_format_error(tmp_path):
    scene = _stretch_scene(2)
    path = tmp_path / "garbage"
    with Writer(path, version=8) as w:
        conns = {}
        for topic, typ, ns, msg in _stretch_messages(scene):
            if topic not in conns:
                conns[topic] = w.add_connection(topic, typ, typestore=TS)
            raw = b"\x00\x01\x00\x00garbage" if topic == "/camera/color/image_raw" else TS.serialize_cdr(msg, typ)
            w.write(conns[topic], ns, raw)
    with pytest.raises(FormatError, match=r"sensor_msgs/msg/Image message on /camera/color/image_raw cannot be "
                                          r"decoded") as err:
        read_bag(path)
    assert "\n" not in str(err.value)


@pytest.mark.parametrize("storage", ["sqlite3", "mcap"])
def test_truncated_or_broken_bag_is_a_format_error(tmp_path, storage):
    frames = [Frame(t=0.1 * k, camera=CAM, T_world_cam=np.eye(4), depth=np.full((48, 64), 1.5, np.float32),
                    rgb=np.zeros((48, 64, 3), np.uint8)) for k in range(10)]
    path = export_bag(frames, tmp_path / "bag", storage=storage)
    data = next(p for p in path.iterdir() if p.suffix in (".db3", ".mcap"))
    with open(data, "r+b") as fh:
        fh.truncate(data.stat().st_size // 2)
    for call in (lambda: list(read_bag(path)), lambda: bag_summary(path)):
        with pytest.raises(FormatError, match="truncated or corrupt") as err:
            call()
        assert "\n" not in str(err.value)
    (path / "metadata.yaml").write_text("rosbag2_bagfile_information: [")
    with pytest.raises(FormatError, match="cannot be opened"):
        read_bag(path)
    (path / "metadata.yaml").unlink()
    with pytest.raises(FormatError, match="no metadata.yaml"):
        read_bag(path)
    with pytest.raises(FormatError, match="no such file"):
        bag_summary(tmp_path / "missing")


def test_export_refuses_an_existing_path_and_leaves_nothing_when_interrupted(tmp_path):
    frames = [Frame(t=0.1 * k, camera=CAM, T_world_cam=np.eye(4), depth=np.ones((48, 64), np.float32))
              for k in range(3)]
    target = tmp_path / "bag"
    target.mkdir()
    (target / "keep.txt").write_text("mine")
    with pytest.raises(ValidationError, match=r"path .*already exists"):
        export_bag(frames, target)
    assert sorted(p.name for p in target.iterdir()) == ["keep.txt"]
    export_bag(frames, target, overwrite=True, storage="mcap")
    assert not (target / "keep.txt").exists()
    with pytest.raises(FormatError, match=r"no colour \(rgb\) topic '/camera/color/image_raw' \(rgb_topic=None"):
        read_bag(target)  # these frames have no colour
    out = list(read_bag(target, BagTopics(rgb_topic=None)))
    assert len(out) == 3 and all(f.rgb is None for f in out)

    def interrupted():
        yield from frames
        raise KeyboardInterrupt

    fresh = tmp_path / "fresh"
    with pytest.raises(KeyboardInterrupt):
        export_bag(interrupted(), fresh)
    bad = frames + [replace(frames[0], depth=np.ones((10, 10), np.float32))]
    with pytest.raises(ValidationError, match=r"frames\[3\]\.depth must be a float array of shape \(48, 64\)"):
        export_bag(bad, fresh)
    assert not fresh.exists() and sorted(p.name for p in tmp_path.iterdir()) == ["bag"]
    with pytest.raises(ValidationError, match="storage must be one of"):
        export_bag(frames, fresh, storage="bag")


def test_bag_topics_validation():
    with pytest.raises(ValidationError, match="rgb_topic must be a ROS topic name"):
        BagTopics(rgb_topic="camera/color")
    with pytest.raises(ValidationError, match="sync_tolerance_s must be a finite number > 0"):
        BagTopics(sync_tolerance_s=-1)
    with pytest.raises(ValidationError, match="pose_sigma_rad must be set together with pose_sigma_m"):
        BagTopics(pose_sigma_m=0.1)
    with pytest.raises(ValidationError, match="depth_topic and rgb_topic must be different"):
        BagTopics(depth_topic="/camera/color/image_raw")
    with pytest.raises(ValidationError, match="camera_frame must be a non-empty tf frame name"):
        BagTopics(camera_frame="")
    t = BagTopics(rgb_topic=None, pose_topic="/odom")
    assert BagTopics.from_dict(t.to_dict()) == t
    with pytest.raises(ValidationError, match="unknown BagTopics field"):
        BagTopics.from_dict({"rgb": "/x"})


def test_importing_tmm_prob_io_does_not_import_rosbags():
    code = "import sys, tmm_prob.io, tmm_prob.io.rosbag; assert 'rosbags' not in sys.modules, 'rosbags imported'"
    env = dict(os.environ, PYTHONPATH=str(Path(__file__).resolve().parents[1]))
    subprocess.run([sys.executable, "-c", code], check=True, env=env, timeout=60)
