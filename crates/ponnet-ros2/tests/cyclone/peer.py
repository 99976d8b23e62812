#!/usr/bin/env python3
"""A ROS 2 camera driver and planner on Eclipse Cyclone DDS, for the node's interop test.

Independent of the node's DDS stack (ros2-client on RustDDS): Cyclone DDS 11 through its
Python binding, with ROS 2's conventions (topics ``rt/<name>``, type names
``<pkg>::msg::dds_::<Msg>_``, XCDR1 as ROS 2's RMWs write it, a camera driver's sensor-data
QoS and a planner's reliable QoS). The ``ponnet_msgs`` types are built from the package's
``.msg`` files, as rosidl would, so a field the node writes differently from its
definition breaks the exchange. Loopback only: the ``lo`` interface, no multicast, peer
127.0.0.1.

Usage: ``peer.py SCENARIO.json RESULTS.json``. The scenario (written by
``tests/cyclone.rs``) lists steps: ``frame`` (publish an RGB-D pair with camera info; wait
for the answer, or make sure none comes), ``request`` (a ``PlacingRequest``), ``stream``
(frames at a rate for a time) and ``burst`` (frames as fast as the writers go). The results
give, per step, what came back and when; the test decides what is right.
"""

import json
import os
import sys
import threading
import time
import types
from dataclasses import dataclass, field

LOOPBACK_ONLY = """<CycloneDDS><Domain Id="any">
  <General><Interfaces><NetworkInterface name="lo"/></Interfaces>
    <AllowMulticast>false</AllowMulticast></General>
  <Discovery><ParticipantIndex>auto</ParticipantIndex>
    <Peers><Peer Address="127.0.0.1"/></Peers></Discovery>
</Domain></CycloneDDS>"""
os.environ["CYCLONEDDS_URI"] = LOOPBACK_ONLY

from cyclonedds.core import Policy, Qos  # noqa: E402
from cyclonedds.domain import DomainParticipant  # noqa: E402
from cyclonedds.idl import IdlStruct, _machinery  # noqa: E402
from cyclonedds.idl.types import array, float32, float64, int32, sequence, uint8, uint32  # noqa: E402
from cyclonedds.pub import DataWriter  # noqa: E402
from cyclonedds.sub import DataReader  # noqa: E402
from cyclonedds.topic import Topic  # noqa: E402


def _byte_sequences_in_one_write():
    """The binding packs a sequence<uint8> with one struct.pack argument per byte (50 ms for
    a 640x480 frame, which would cap the camera near 10 Hz); write and read it as one block
    of bytes instead. The wire format is the same: a uint32 count, then the bytes."""
    machine = _machinery.PlainCdrV2SequenceOfPrimitiveMachine
    serialize, deserialize = machine.serialize, machine.deserialize

    def fast_serialize(self, buffer, value, *args, **kwargs):
        if self.code != "B" or not isinstance(value, (bytes, bytearray)):
            return serialize(self, buffer, value, *args, **kwargs)
        buffer.align(4)
        buffer.write("I", 4, len(value))
        buffer.write_bytes(value)

    def fast_deserialize(self, buffer, *args, **kwargs):
        if self.code != "B":
            return deserialize(self, buffer, *args, **kwargs)
        buffer.align(4)
        return buffer.read_bytes(buffer.read("I", 4))

    machine.serialize, machine.deserialize = fast_serialize, fast_deserialize


_byte_sequences_in_one_write()


@dataclass
class Time(IdlStruct, typename="builtin_interfaces::msg::dds_::Time_"):
    sec: int32
    nanosec: uint32


@dataclass
class Header(IdlStruct, typename="std_msgs::msg::dds_::Header_"):
    stamp: Time
    frame_id: str


@dataclass
class Image(IdlStruct, typename="sensor_msgs::msg::dds_::Image_"):
    header: Header
    height: uint32
    width: uint32
    encoding: str
    is_bigendian: uint8
    step: uint32
    data: sequence[uint8]


@dataclass
class RegionOfInterest(IdlStruct, typename="sensor_msgs::msg::dds_::RegionOfInterest_"):
    x_offset: uint32
    y_offset: uint32
    height: uint32
    width: uint32
    do_rectify: bool


@dataclass
class CameraInfo(IdlStruct, typename="sensor_msgs::msg::dds_::CameraInfo_"):
    header: Header
    height: uint32
    width: uint32
    distortion_model: str
    d: sequence[float64]
    k: array[float64, 9]
    r: array[float64, 9]
    p: array[float64, 12]
    binning_x: uint32
    binning_y: uint32
    roi: RegionOfInterest


# The .msg field types the ponnet_msgs files use, as IDL types.
MSG_TYPES = {
    "float32": float32,
    "float64": float64,
    "uint32": uint32,
    "int32": int32,
    "uint8": uint8,
    "bool": bool,
    "string": str,
    "std_msgs/Header": Header,
    "sensor_msgs/RegionOfInterest": RegionOfInterest,
}


def msg_type(path):
    """The IDL struct of a ROS ``.msg`` file of ``ponnet_msgs`` (fields in file order)."""
    name = os.path.splitext(os.path.basename(path))[0]
    fields = []
    with open(path) as f:
        for line in f:
            line = line.split("#", 1)[0].strip()
            if not line:
                continue
            type_name, field_name = line.split()
            if type_name not in MSG_TYPES:
                raise SystemExit(f"{path}: field {field_name}: type {type_name} is not known here")
            fields.append((field_name, MSG_TYPES[type_name]))
    typename = f"ponnet_msgs::msg::dds_::{name}_"
    cls = types.new_class(name, (IdlStruct,), {"typename": typename},
                          lambda ns: ns.update({"__annotations__": dict(fields)}))
    return dataclass(cls)


def qos(reliable, depth):
    """ROS 2's QoS as rmw_cyclonedds sets it: volatile, keep last, XCDR1."""
    reliability = (Policy.Reliability.Reliable(max_blocking_time=1_000_000_000) if reliable
                   else Policy.Reliability.BestEffort)
    return Qos(reliability, Policy.History.KeepLast(depth), Policy.Durability.Volatile,
               Policy.DataRepresentation(use_cdrv0_representation=True))


def dds_topic(name):
    """ROS 2's DDS topic name for a ROS topic."""
    return "rt/" + name.lstrip("/")


@dataclass
class Received:
    """Everything the node published, by stamp, with the time it arrived."""
    lock: threading.Lock = field(default_factory=threading.Lock)
    risk: dict = field(default_factory=dict)
    maps: dict = field(default_factory=dict)

    def answer(self, stamp):
        with self.lock:
            return self.risk.get(stamp)


class Peer:
    """The camera driver's and planner's writers, and readers of the node's outputs."""

    def __init__(self, scenario):
        start = time.monotonic()
        self.dp = DomainParticipant(scenario["domain"])
        t = scenario["topics"]
        msg_dir = scenario["msg_dir"]
        self.collision_risk = msg_type(os.path.join(msg_dir, "CollisionRisk.msg"))
        self.placing_request = msg_type(os.path.join(msg_dir, "PlacingRequest.msg"))
        sensor = qos(reliable=False, depth=5)  # rmw_qos_profile_sensor_data
        default = qos(reliable=True, depth=10)  # rmw_qos_profile_default
        self.rgb = self.writer(t["rgb"], Image, sensor)
        self.depth = self.writer(t["depth"], Image, sensor)
        self.info = self.writer(t["camera_info"], CameraInfo, sensor)
        self.request = self.writer(t["request"], self.placing_request, default)
        outputs = qos(reliable=True, depth=1000)
        self.risk_reader = self.reader(t["collision_risk"], self.collision_risk, outputs)
        self.map_readers = {leaf: self.reader(t[leaf], Image, outputs)
                            for leaf in ("attention_rgb", "attention_depth")}
        self.received = Received()
        self.stop = threading.Event()
        self.thread = threading.Thread(target=self.take_loop, daemon=True)
        self.thread.start()
        self.discovery_s = self.wait_matched(start, scenario["discovery_timeout_s"])
        self.camera_info = scenario["camera_info"]

    def writer(self, name, cls, q):
        return DataWriter(self.dp, Topic(self.dp, dds_topic(name), cls), qos=q)

    def reader(self, name, cls, q):
        return DataReader(self.dp, Topic(self.dp, dds_topic(name), cls), qos=q)

    def wait_matched(self, start, timeout):
        """Seconds until every writer and reader matched the node's endpoint, or None."""
        writers = [self.rgb, self.depth, self.info, self.request]
        readers = [self.risk_reader, *self.map_readers.values()]
        while time.monotonic() - start < timeout:
            if (all(w.get_matched_subscriptions() for w in writers)
                    and all(r.get_matched_publications() for r in readers)):
                return time.monotonic() - start
            time.sleep(0.01)
        return None

    def take_loop(self):
        while not self.stop.is_set():
            got = False
            for msg in self.risk_reader.take(N=100):
                got = True
                stamp = (msg.header.stamp.sec, msg.header.stamp.nanosec)
                answer = {"stamp": list(stamp), "frame_id": msg.header.frame_id,
                          "p_dc": msg.p_dc, "damaging_collision": msg.damaging_collision,
                          "threshold": msg.threshold,
                          "roi": [msg.roi.x_offset, msg.roi.y_offset, msg.roi.width,
                                  msg.roi.height],
                          "received": time.monotonic()}
                with self.received.lock:
                    self.received.risk[stamp] = answer
            for leaf, reader in self.map_readers.items():
                for img in reader.take(N=100):
                    got = True
                    stamp = (img.header.stamp.sec, img.header.stamp.nanosec)
                    with self.received.lock:
                        self.received.maps.setdefault(stamp, {})[leaf] = {
                            "encoding": img.encoding, "width": img.width,
                            "height": img.height, "step": img.step, "len": len(img.data)}
            if not got:
                time.sleep(0.001)

    def publish(self, frame, stamp):
        """Camera info, RGB and depth with one stamp, as a driver sends a frame."""
        header = Header(Time(*stamp), "camera_color_optical_frame")
        c = self.camera_info
        self.info.write(CameraInfo(header, c["height"], c["width"], "plumb_bob", [0.0] * 5,
                                   c["k"], [1.0, 0, 0, 0, 1.0, 0, 0, 0, 1.0], [0.0] * 12, 0, 0,
                                   RegionOfInterest(0, 0, 0, 0, False)))
        for writer, image in ((self.rgb, frame["rgb"]), (self.depth, frame["depth"])):
            writer.write(Image(header, image["height"], image["width"], image["encoding"], 0,
                               image["step"], image["data"]))


def load_images(step, base):
    frame = {}
    for key in ("rgb", "depth"):
        image = dict(step[key])
        with open(os.path.join(base, image.pop("file")), "rb") as f:
            image["data"] = f.read()
        frame[key] = image
    return frame


def stamp_plus(stamp, ns):
    total = stamp[0] * 1_000_000_000 + stamp[1] + ns
    return (total // 1_000_000_000, total % 1_000_000_000)


def run_frame(peer, step, frame):
    """Sends the frame until answered (or, if no answer is expected, a few times)."""
    stamp = tuple(step["stamp"])
    start = time.monotonic()
    if not step["expect_answer"]:
        for _ in range(3):
            peer.publish(frame, stamp)
            time.sleep(0.2)
        time.sleep(step["quiet_s"])
        return {"answer": peer.received.answer(stamp), "sent": 3}
    sent = 0
    while time.monotonic() - start < step["timeout_s"]:
        peer.publish(frame, stamp)
        sent += 1
        until = time.monotonic() + step["resend_ms"] / 1000
        while time.monotonic() < until:
            answer = peer.received.answer(stamp)
            if answer is not None:
                # The maps go out before the risk; give them a moment to arrive.
                time.sleep(0.2)
                with peer.received.lock:
                    maps = peer.received.maps.get(stamp, {})
                return {"answer": answer, "maps": maps, "sent": sent,
                        "round_trip_ms": (answer["received"] - start) * 1000}
            time.sleep(0.005)
    return {"answer": None, "sent": sent}


def run_request(peer, step):
    roi = step["roi"]
    target = step["target"]
    peer.request.write(peer.placing_request(
        roi=RegionOfInterest(roi[0], roi[1], roi[3], roi[2], False),
        target_width=target[0], target_height=target[1], target_length=target[2],
        camera_height=step["camera_height"]))
    acked = peer.request.wait_for_acks(2_000_000_000)
    time.sleep(step.get("settle_s", 0.3))
    return {"acked": bool(acked)}


def run_stream(peer, step, frame):
    """Frames at ``hz`` for ``seconds`` (or ``count`` frames with ``hz`` 0: a burst), their
    stamps ``period_ns`` apart; each answer's latency and its arrival since the first send."""
    first = tuple(step["stamp"])
    sent = []
    start = time.monotonic()
    i = 0
    while True:
        if step["hz"] > 0:
            if time.monotonic() - start >= step["seconds"]:
                break
            wait = start + i / step["hz"] - time.monotonic()
            if wait > 0:
                time.sleep(wait)
        elif i >= step["count"]:
            break
        stamp = stamp_plus(first, i * step["period_ns"])
        peer.publish(frame, stamp)
        sent.append((stamp, time.monotonic()))
        i += 1
    time.sleep(step["drain_s"])
    answered, latency, answered_s = [], [], []
    for stamp, at in sent:
        answer = peer.received.answer(stamp)
        if answer is not None:
            answered.append(list(stamp))
            latency.append((answer["received"] - at) * 1000)
            answered_s.append(answer["received"] - start)
    return {"sent": [list(s) for s, _ in sent], "answered": answered,
            "latency_ms": latency, "answered_s": answered_s,
            "send_s": sent[-1][1] - start if sent else 0.0}


def main():
    scenario_path, results_path = sys.argv[1], sys.argv[2]
    with open(scenario_path) as f:
        scenario = json.load(f)
    base = os.path.dirname(os.path.abspath(scenario_path))
    peer = Peer(scenario)
    results = {"discovery_s": peer.discovery_s, "steps": []}
    if peer.discovery_s is not None:
        for step in scenario["steps"]:
            if step["op"] == "request":
                out = run_request(peer, step)
            elif step["op"] == "frame":
                out = run_frame(peer, step, load_images(step, base))
            else:
                out = run_stream(peer, step, load_images(step, base))
            out["name"] = step["name"]
            results["steps"].append(out)
            print(f"peer: {step['name']}: done", file=sys.stderr, flush=True)
    peer.stop.set()
    peer.thread.join()
    tmp = results_path + ".tmp"
    with open(tmp, "w") as f:
        json.dump(results, f)
    os.replace(tmp, results_path)


if __name__ == "__main__":
    main()
