"""Fixtures and checks of copa's MCAP support written with the upstream Python packages.

    python mcap_fixtures.py ros2 OUT.mcap            # ROS 2 bag via mcap-ros2-support
    python mcap_fixtures.py foxglove-protobuf OUT.mcap
    python mcap_fixtures.py check FILE.mcap          # read a copa-written file with the mcap package

Pinned packages (install them in a throwaway venv):
    mcap==1.6.0 mcap-ros2-support==0.6.0 mcap-protobuf-support==0.6.0
    foxglove-schemas-protobuf==0.4.0 protobuf==7.37.0 zstandard==0.26.0 lz4==4.4.5

The pixel values follow formulas that copa's tests check (see crates/copa-capture/tests/mcap.rs):
camera `camera`: 8x6, fx = fy = 10, cx = 3.5, cy = 2.5, colour (10u, 20v, 100 + u + v),
aligned 16UC1 depth 500 + 10u + v millimetres (0 at u = v = 0); camera `cam2`: bgr8 of the same
colours, 32FC1 depth 0.8 m from a depth camera 2 cm along x of the colour camera (not registered).
"""

import json
import struct
import sys

TIME = "MSG: builtin_interfaces/Time\nint32 sec\nuint32 nanosec\n"
SEP = "=" * 80 + "\n"
HEADER = "MSG: std_msgs/Header\nbuiltin_interfaces/Time stamp\nstring frame_id\n"


def with_header(body):
    return body + SEP + HEADER + SEP + TIME


DEFS = {
    "sensor_msgs/msg/Image": with_header(
        "std_msgs/Header header\nuint32 height\nuint32 width\nstring encoding\n"
        "uint8 is_bigendian\nuint32 step\nuint8[] data\n"
    ),
    "sensor_msgs/msg/CameraInfo": "std_msgs/Header header\nuint32 height\nuint32 width\n"
    "string distortion_model\nfloat64[] d\nfloat64[9] k\nfloat64[9] r\nfloat64[12] p\n"
    "uint32 binning_x\nuint32 binning_y\nsensor_msgs/RegionOfInterest roi\n"
    + SEP + HEADER + SEP + TIME + SEP
    + "MSG: sensor_msgs/RegionOfInterest\nuint32 x_offset\nuint32 y_offset\nuint32 height\n"
    "uint32 width\nbool do_rectify\n",
    "tf2_msgs/msg/TFMessage": "geometry_msgs/TransformStamped[] transforms\n" + SEP
    + "MSG: geometry_msgs/TransformStamped\nstd_msgs/Header header\nstring child_frame_id\n"
    "Transform transform\n" + SEP + HEADER + SEP + TIME + SEP
    + "MSG: geometry_msgs/Transform\nVector3 translation\nQuaternion rotation\n" + SEP
    + "MSG: geometry_msgs/Vector3\nfloat64 x\nfloat64 y\nfloat64 z\n" + SEP
    + "MSG: geometry_msgs/Quaternion\nfloat64 x\nfloat64 y\nfloat64 z\nfloat64 w\n",
    "sensor_msgs/msg/JointState": with_header(
        "std_msgs/Header header\nstring[] name\nfloat64[] position\nfloat64[] velocity\n"
        "float64[] effort\n"
    ),
    "std_msgs/msg/String": "string data\n",
}

W, H = 8, 6
K = [10.0, 0.0, 3.5, 0.0, 10.0, 2.5, 0.0, 0.0, 1.0]


def colour(u, v):
    return (10 * u, 20 * v, 100 + u + v)


def header(t_ns, frame):
    return {"stamp": {"sec": t_ns // 10**9, "nanosec": t_ns % 10**9}, "frame_id": frame}


def info(t_ns, frame):
    return {
        "header": header(t_ns, frame), "height": H, "width": W, "distortion_model": "plumb_bob",
        "d": [0.0] * 5, "k": K, "r": [1.0, 0, 0, 0, 1.0, 0, 0, 0, 1.0],
        "p": [10.0, 0, 3.5, 0, 0, 10.0, 2.5, 0, 0, 0, 1.0, 0], "binning_x": 0, "binning_y": 0,
        "roi": {"x_offset": 0, "y_offset": 0, "height": 0, "width": 0, "do_rectify": False},
    }


def tf(t_ns, parent, child, xyz, xyzw):
    return {
        "header": header(t_ns, parent), "child_frame_id": child,
        "transform": {"translation": dict(zip("xyz", xyz)), "rotation": dict(zip("xyzw", xyzw))},
    }


def write_ros2(path):
    from mcap_ros2.writer import Writer

    with open(path, "wb") as f:
        w = Writer(f)
        s = {name: w.register_msgdef(name, text) for name, text in DEFS.items()}
        t0 = 1_700_000_000 * 10**9
        # Camera looking straight down from 1 m: optical z = world -z, x = world -y... any rotation
        # works; this one is 180 degrees about world x.
        statics = [
            tf(t0, "panda_link0", "camera_link", (0.5, 0.0, 1.0), (1.0, 0.0, 0.0, 0.0)),
            tf(t0, "camera_link", "camera_color_optical_frame", (0.0, 0.0, 0.0), (0, 0, 0, 1.0)),
            tf(t0, "panda_link0", "cam2_color_optical_frame", (0.3, 0.2, 0.9), (1.0, 0, 0, 0)),
            tf(t0, "cam2_color_optical_frame", "cam2_depth_optical_frame", (0.02, 0, 0), (0, 0, 0, 1.0)),
        ]
        w.write_message("/tf_static", s["tf2_msgs/msg/TFMessage"], {"transforms": statics}, t0, t0)
        rgb = bytes(c for v in range(H) for u in range(W) for c in colour(u, v))
        bgr = bytes(c for v in range(H) for u in range(W) for c in reversed(colour(u, v)))
        mm = [0 if u == v == 0 else 500 + 10 * u + v for v in range(H) for u in range(W)]
        depth16 = struct.pack("<%dH" % len(mm), *mm)
        depth32 = struct.pack("<%df" % (W * H), *([0.8] * (W * H)))
        for i in range(3):
            t = t0 + i * 100_000_000
            cam = "/camera/camera"
            w.write_message(cam + "/color/camera_info", s["sensor_msgs/msg/CameraInfo"],
                            info(t, "camera_color_optical_frame"), t, t)
            w.write_message(cam + "/aligned_depth_to_color/camera_info",
                            s["sensor_msgs/msg/CameraInfo"], info(t, "camera_color_optical_frame"), t, t)
            w.write_message(cam + "/color/image_raw", s["sensor_msgs/msg/Image"], {
                "header": header(t, "camera_color_optical_frame"), "height": H, "width": W,
                "encoding": "rgb8", "is_bigendian": 0, "step": 3 * W, "data": rgb}, t, t)
            td = t + 10_000_000
            w.write_message(cam + "/aligned_depth_to_color/image_raw", s["sensor_msgs/msg/Image"], {
                "header": header(td, "camera_color_optical_frame"), "height": H, "width": W,
                "encoding": "16UC1", "is_bigendian": 0, "step": 2 * W, "data": depth16}, td, td)
            w.write_message("/cam2/cam2/color/camera_info", s["sensor_msgs/msg/CameraInfo"],
                            info(t, "cam2_color_optical_frame"), t, t)
            w.write_message("/cam2/cam2/depth/camera_info", s["sensor_msgs/msg/CameraInfo"],
                            info(t, "cam2_depth_optical_frame"), t, t)
            w.write_message("/cam2/cam2/color/image_raw", s["sensor_msgs/msg/Image"], {
                "header": header(t, "cam2_color_optical_frame"), "height": H, "width": W,
                "encoding": "bgr8", "is_bigendian": 0, "step": 3 * W, "data": bgr}, t, t)
            w.write_message("/cam2/cam2/depth/image_rect_raw", s["sensor_msgs/msg/Image"], {
                "header": header(t, "cam2_depth_optical_frame"), "height": H, "width": W,
                "encoding": "32FC1", "is_bigendian": 0, "step": 4 * W, "data": depth32}, t, t)
            w.write_message("/joint_states", s["sensor_msgs/msg/JointState"], {
                "header": header(t, ""), "name": ["panda_joint%d" % j for j in range(1, 8)],
                "position": [0.1 * i + 0.01 * j for j in range(7)], "velocity": [], "effort": []}, t, t)
            w.write_message("/chatter", s["std_msgs/msg/String"], {"data": "frame %d" % i}, t, t)
        w.finish()


def write_foxglove_protobuf(path):
    from foxglove_schemas_protobuf.CameraCalibration_pb2 import CameraCalibration
    from foxglove_schemas_protobuf.FrameTransforms_pb2 import FrameTransforms
    from foxglove_schemas_protobuf.RawImage_pb2 import RawImage
    from mcap_protobuf.writer import Writer

    t0 = 1_700_000_000 * 10**9
    with open(path, "wb") as f:
        w = Writer(f)
        for i in range(2):
            t = t0 + i * 50_000_000
            tfs = FrameTransforms()
            x = tfs.transforms.add()
            x.timestamp.FromNanoseconds(t)
            x.parent_frame_id = "world"
            x.child_frame_id = "cam"
            x.translation.x, x.translation.y, x.translation.z = 0.1, -0.2, 0.7
            x.rotation.x, x.rotation.y, x.rotation.z, x.rotation.w = 1.0, 0.0, 0.0, 0.0
            w.write_message("/tf", tfs, log_time=t, publish_time=t)
            cal = CameraCalibration(frame_id="cam", width=W, height=H, distortion_model="plumb_bob",
                                    D=[0.0] * 5, K=K, R=[1, 0, 0, 0, 1, 0, 0, 0, 1],
                                    P=[10, 0, 3.5, 0, 0, 10, 2.5, 0, 0, 0, 1, 0])
            cal.timestamp.FromNanoseconds(t)
            w.write_message("/cam/calibration", cal, log_time=t, publish_time=t)
            rgb = bytes(c for v in range(H) for u in range(W) for c in colour(u, v))
            img = RawImage(frame_id="cam", width=W, height=H, encoding="rgb8", step=3 * W, data=rgb)
            img.timestamp.FromNanoseconds(t)
            w.write_message("/cam/color", img, log_time=t, publish_time=t)
            depth = struct.pack("<%df" % (W * H), *[0.5 + 0.01 * u for v in range(H) for u in range(W)])
            d = RawImage(frame_id="cam", width=W, height=H, encoding="32FC1", step=4 * W, data=depth)
            d.timestamp.FromNanoseconds(t)
            w.write_message("/cam/depth", d, log_time=t, publish_time=t)
        w.finish()


def check(path):
    """Reads a copa-written Foxglove MCAP with the mcap package; prints a JSON summary."""
    from mcap.reader import make_reader

    out = {"topics": {}, "entities": []}
    with open(path, "rb") as f:
        reader = make_reader(f)
        for schema, channel, message in reader.iter_messages():
            t = out["topics"].setdefault(channel.topic, {"schema": schema.name, "count": 0})
            t["count"] += 1
            if channel.message_encoding == "json":
                body = json.loads(message.data)
                if schema.name == "foxglove.SceneUpdate":
                    out["entities"] += [e["id"] for e in body["entities"]]
                if schema.name == "foxglove.PointCloud":
                    t["points"] = len(body["data"]) * 3 // 4 // body["point_stride"]
    print(json.dumps(out, sort_keys=True))


if __name__ == "__main__":
    cmd, arg = sys.argv[1], sys.argv[2]
    {"ros2": write_ros2, "foxglove-protobuf": write_foxglove_protobuf, "check": check}[cmd](arg)
