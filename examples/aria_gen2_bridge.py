#!/usr/bin/env python3
"""Bridge: Aria Gen 2 glasses (client SDK streaming) -> primereach live protocol.

    aria_gen2 auth pair                      # once, with the Aria companion app
    examples/aria_gen2_bridge.py --to tcp://RECEIVER:5555 [--stream my-headset] [--profile mp_streaming_demo]
    examples/aria_gen2_bridge.py --to tcp://RECEIVER:5555 --simulate 30     # no glasses, no SDK: synthetic data
    # with CURVE keys (primereach keys generate; the receiver lists headset.pub in --curve-allow):
    examples/aria_gen2_bridge.py --to tcp://RECEIVER:5555 --curve-key keys/headset.key --curve-server keys/recv.pub

The glasses run eye tracking, VIO and hand tracking on the device and stream the results; the
client SDK's StreamReceiver calls back per result. This bridge turns those callbacks into the live
protocol (../shared/spec/live-protocol.md): hello, then every 100 ms one batch per type (pose,
gaze, hands; device-clock nanoseconds), then bye. The protocol part (LiveClient) is plain Python
with pyzmq + msgpack (Debian: python3-zmq python3-msgpack) and is importable and testable without
the SDK (`--simulate`); the SDK part (run_sdk and the Gen2Callbacks converters) is isolated below
and imports the SDK only when run.

What was verified about the SDK, and where (nothing here was run against an SDK or glasses; the
SDK cannot be installed in this project's environment):
  * Module names, device control and the receiver — the official Gen 2 samples and docs:
    `import aria.sdk_gen2 as sdk_gen2`, `import aria.stream_receiver as receiver`,
    sdk_gen2.DeviceClient() / DeviceClientConfig() / set_client_config() / connect(),
    sdk_gen2.HttpStreamingConfig().profile_name, device.set_streaming_config(), start_streaming(),
    stop_streaming(), sdk_gen2.HttpServerConfig() with .address = "0.0.0.0", .port = 6768,
    receiver.StreamReceiver(enable_image_decoding=..., enable_raw_stream=...), set_server_config(),
    register_eye_gaze_callback, register_hand_pose_callback, register_vio_callback,
    register_device_calib_callback, start_server(); queue sizes set_eye_gaze_queue_size,
    set_hand_pose_queue_size, set_vio_queue_size.
    Sources: https://facebookresearch.github.io/projectaria_tools/gen2/ark/client-sdk/python-sdk/streaming-example
    (device_streaming.py walkthrough), https://facebookresearch.github.io/projectaria_tools/gen2/technical-specs/client-sdk/api,
    and the Gen 2 streaming viewer sample (AriaStreamManager, `_setup_callbacks`, `_setup_real_time`).
  * EyeGaze fields — projectaria_tools core/python/MpsPyBind.h (facebookresearch/projectaria_tools):
    tracking_timestamp ("in device time domain"; a datetime.timedelta in Python, microsecond
    resolution), yaw and pitch ("radians in CPF frame"), depth ("0 indicates that the depth is not
    available"), combined_gaze_valid.
  * HandTrackingResult — same file: tracking_timestamp, left_hand / right_hand ("None if no valid
    pose was found"), OneSide.confidence, get_wrist_position_device(), get_palm_position_device().
  * VIO — FrontendOutput bindings and projectaria_tools' aria_data_plotter.py (plot_vio_data):
    capture_timestamp_ns, transform_odometry_bodyimu, transform_bodyimu_device, with
    T_odometry_device = transform_odometry_bodyimu @ transform_bodyimu_device, and the quality
    gate status == VioStatus.VALID and pose_quality == TrackingQuality.GOOD.
    (register_vio_high_frequency_callback gives OpenLoopTrajectoryPose at ~800 Hz with
    tracking_timestamp and transform_odometry_device; not used: the protocol wants ~10 Hz VIO.)
Not verified (assumptions, each marked ASSUMPTION below):
  * that all three callbacks' timestamps are the same device clock (the docs say "device time" for
    EyeGaze; capture_timestamp_ns is assumed to be device time too);
  * the calibration callback's argument: the streaming viewer sample receives a DeviceCalibration,
    the device_streaming.py sample prints a JSON string; both are handled
    (calibration.device_calibration_from_json_string for the string); and that
    DeviceCalibration.get_transform_device_cpf() is meaningful for Gen 2 (it is for Gen 1). Without
    it the hello carries no T_device_cpf and the receiver uses the Gen 1 CAD default (approximate);
  * that the VIO odometry frame is gravity-aligned with +z up (world_up "z"; MPS open-loop files
    have gravity_z_odometry = -9.81, and the bridge checks gravity_in_odometry when present);
  * the streaming profile name that enables the machine-perception streams ("profile9" in the
    official sample, "mp_streaming_demo" in public code): --profile.
"""

import argparse
import math
import signal
import sys
import threading
import time

import msgpack
import zmq

PROTOCOL_VERSION = 1


def log(msg):
    print(f"[aria_gen2_bridge] {msg}", file=sys.stderr, flush=True)


# =============================================================================== protocol (no SDK)

# read_curve_keys and use_curve are the same in both examples on purpose: each example is one file
# that runs alone (a bridge machine carries only itself).
def read_curve_keys(path):
    """A primereach key file (primereach keys generate DIR --name NAME): NAME.key holds
    'public = ...' and 'secret = ...', NAME.pub only 'public = ...' (Z85)."""
    keys = {}
    with open(path) as f:
        for line in f:
            line = line.strip()
            if line and not line.startswith("#"):
                name, _, value = line.partition("=")
                keys[name.strip()] = value.strip().encode()
    return keys


def use_curve(sock, curve_key, curve_server):
    """CURVE client (README "Security between machines"): this end's NAME.key and the
    receiver's NAME.pub. The receiver must list this end's NAME.pub in its --curve-allow."""
    if not curve_key and not curve_server:
        return
    if not (curve_key and curve_server):
        raise ValueError("CURVE needs both --curve-key (this end's NAME.key) and --curve-server (the receiver's NAME.pub)")
    own, server = read_curve_keys(curve_key), read_curve_keys(curve_server)
    sock.curve_secretkey = own["secret"]
    sock.curve_publickey = own["public"]
    sock.curve_serverkey = server["public"]


class LiveClient:
    """A live protocol client: thread-safe sample intake, batches every `batch_ms` of wall time,
    one PUSH socket, every send ZMQ_DONTWAIT (a message the queue cannot take is counted in
    `counts["could_not_send"]` and dropped, never waited for). Samples wait in bounded buffers;
    when a buffer is full the oldest sample is dropped and counted (`buffer_overflow`).

    Use: start(T_device_cpf=None) sends hello; add_pose/add_gaze/add_hands from any thread;
    close() flushes, sends bye and lingers so queued messages drain.
    """

    TYPES = ("pose", "gaze", "hands")

    def __init__(self, endpoint, stream, dataset="live", device="aria-gen2", world_up="z",
                 has=("pose", "gaze", "hands"), batch_ms=100.0, hwm=10000, linger_ms=5000,
                 max_buffer=100000, context=None, curve_key=None, curve_server=None):
        if not (1 <= len(stream) <= 128 and all(c.isascii() and (c.isalnum() or c in "._-") for c in stream)):
            raise ValueError(f"stream id '{stream}': 1-128 characters of [A-Za-z0-9._-]")
        if world_up not in ("y", "z"):
            raise ValueError("world_up must be 'y' or 'z'")
        self.endpoint, self.stream = endpoint, stream
        self.dataset, self.device, self.world_up, self.has = dataset, device, world_up, list(has)
        self.batch_s = batch_ms / 1000.0
        self.max_buffer = max_buffer
        self.ctx = context or zmq.Context.instance()
        self.sock = self.ctx.socket(zmq.PUSH)
        self.sock.setsockopt(zmq.SNDHWM, hwm)
        self.sock.setsockopt(zmq.LINGER, linger_ms)
        use_curve(self.sock, curve_key, curve_server)
        self.sock.connect(endpoint)  # the receiver may start later: messages queue meanwhile
        self.lock = threading.Lock()
        self.buffers = {t: [] for t in self.TYPES}
        self.seq = 0
        self.counts = {"messages_sent": 0, "could_not_send": 0, "buffer_overflow": 0,
                       "samples_sent": {t: 0 for t in self.TYPES}, "samples_in": {t: 0 for t in self.TYPES}}
        self._stop = threading.Event()
        self._thread = None
        self._started = False

    # ---- intake (any thread) ----------------------------------------------------------
    def _add(self, kind, row):
        with self.lock:
            buf = self.buffers[kind]
            if len(buf) >= self.max_buffer:
                del buf[0]
                self.counts["buffer_overflow"] += 1
            buf.append(row)
            self.counts["samples_in"][kind] += 1

    def add_pose(self, t_ns, T_world_device):
        """T_world_device: 16 floats, row-major 4×4, metres."""
        m = [float(v) for v in T_world_device]
        if len(m) != 16:
            raise ValueError("T_world_device needs 16 values")
        self._add("pose", (int(t_ns), m))

    def add_gaze(self, t_ns, yaw_rad, pitch_rad, depth_m=None):
        """Yaw/pitch in CPF (projectaria_tools convention); depth None/NaN/<=0 = unknown."""
        d = math.nan if depth_m is None or not (depth_m > 0) else float(depth_m)
        self._add("gaze", (int(t_ns), float(yaw_rad), float(pitch_rad), d))

    def add_hands(self, t_ns, left_wrist, right_wrist, left_palm=None, right_palm=None, left_conf=0.0, right_conf=0.0):
        """Device frame, metres; conf 0 = that hand not tracked (its positions may be None)."""
        nan3 = [math.nan] * 3

        def v3(p, conf):
            if p is None or conf <= 0:
                return nan3
            return [float(c) for c in p][:3]

        lc, rc = max(0.0, float(left_conf)), max(0.0, float(right_conf))
        lw, rw = v3(left_wrist, lc), v3(right_wrist, rc)
        lp = v3(left_palm, lc) if left_palm is not None else lw
        rp = v3(right_palm, rc) if right_palm is not None else rw
        self._add("hands", (int(t_ns), lw, rw, lp, rp, lc, rc))

    # ---- sending -----------------------------------------------------------------------
    def _send(self, msg, retry_s=0.0):
        data = msgpack.packb(msg, use_bin_type=True)
        deadline = time.monotonic() + retry_s
        while True:
            try:
                self.sock.send(data, flags=zmq.DONTWAIT)
                self.counts["messages_sent"] += 1
                return True
            except zmq.Again:
                if time.monotonic() >= deadline:
                    self.counts["could_not_send"] += 1
                    return False
                time.sleep(0.01)

    def _message(self, kind, rows):
        m = {"v": PROTOCOL_VERSION, "stream": self.stream, "seq": self.seq, "type": kind, "t_ns": [r[0] for r in rows]}
        self.seq += 1
        if kind == "pose":
            m["T_world_device"] = [v for r in rows for v in r[1]]
        elif kind == "gaze":
            m["yaw_rad"] = [r[1] for r in rows]
            m["pitch_rad"] = [r[2] for r in rows]
            m["depth_m"] = [r[3] for r in rows]
        else:
            for i, key in enumerate(("left_wrist", "right_wrist", "left_palm", "right_palm"), start=1):
                m[key] = [v for r in rows for v in r[i]]
            m["left_conf"] = [r[5] for r in rows]
            m["right_conf"] = [r[6] for r in rows]
        return m

    def flush(self):
        """Sends one batch per type of what has arrived, in order of each batch's last sample."""
        with self.lock:
            taken = {k: v for k, v in self.buffers.items() if v}
            self.buffers = {t: [] for t in self.TYPES}
        batches = []
        for kind, rows in taken.items():
            rows.sort(key=lambda r: r[0])  # callbacks of one type normally come in order already
            batches.append((rows[-1][0], self.TYPES.index(kind), kind, rows))
        for _, _, kind, rows in sorted(batches, key=lambda b: (b[0], b[1])):
            if self._send(self._message(kind, rows)):
                self.counts["samples_sent"][kind] += len(rows)

    def _loop(self):
        next_t = time.monotonic()
        while not self._stop.is_set():
            next_t += self.batch_s
            self._stop.wait(max(0.0, next_t - time.monotonic()))
            self.flush()

    def start(self, T_device_cpf=None):
        """Sends hello (seq 0) and starts the batching thread."""
        hello = {"v": PROTOCOL_VERSION, "stream": self.stream, "seq": 0, "type": "hello", "dataset": self.dataset,
                 "device": self.device, "world_up": self.world_up, "has": self.has}
        if T_device_cpf is not None:
            hello["T_device_cpf"] = [float(v) for v in T_device_cpf]
        self.seq = 1
        self._send(hello, retry_s=1.0)
        self._started = True
        self._thread = threading.Thread(target=self._loop, name="live-client", daemon=True)
        self._thread.start()

    def close(self):
        """Flushes, sends bye, closes (lingering up to linger_ms for queued messages)."""
        if self._started:
            self._stop.set()
            self._thread.join()
            self.flush()
            self._send({"v": PROTOCOL_VERSION, "stream": self.stream, "seq": self.seq, "type": "bye"}, retry_s=1.0)
            self.seq += 1
        self.sock.close()


# =============================================================================== SDK part

def timedelta_ns(td):
    """A datetime.timedelta (how pybind11 hands std::chrono durations to Python) in integer ns."""
    return ((td.days * 86400 + td.seconds) * 1_000_000 + td.microseconds) * 1000


def matrix16(se3):
    """A projectaria_tools SE3 as 16 row-major floats (to_matrix() is a 4×4 numpy array)."""
    m = se3.to_matrix()
    rows = m.tolist() if hasattr(m, "tolist") else m
    while rows and isinstance(rows[0], (list, tuple)) and rows and isinstance(rows[0][0], (list, tuple)):
        rows = rows[0]  # a batch of one (1×4×4)
    flat = [float(v) for row in rows for v in (row if isinstance(row, (list, tuple)) else [row])]
    if len(flat) != 16:
        raise ValueError(f"expected a 4x4 transform, got {len(flat)} values")
    return flat


def enum_name(v):
    return getattr(v, "name", str(v)).split(".")[-1]


class Gen2Callbacks:
    """SDK callbacks → LiveClient. Counts what it skips (invalid gaze, bad VIO)."""

    def __init__(self, client):
        self.client = client
        self.skipped = {"gaze_invalid": 0, "vio_not_good": 0, "gravity_not_z": 0}
        self.T_device_cpf = None
        self.calibrated = threading.Event()
        self._gravity_checked = False

    def on_eye_gaze(self, g):
        # EyeGaze: tracking_timestamp (timedelta, device time), yaw/pitch (rad, CPF), depth (0 = unknown).
        if not getattr(g, "combined_gaze_valid", True):
            self.skipped["gaze_invalid"] += 1
            return
        self.client.add_gaze(timedelta_ns(g.tracking_timestamp), g.yaw, g.pitch, g.depth)

    def on_hand_pose(self, h):
        # HandTrackingResult: left_hand / right_hand are None when not found; positions in the device frame.
        def side(s):
            if s is None:
                return None, None, 0.0
            return s.get_wrist_position_device(), s.get_palm_position_device(), float(s.confidence)

        lw, lp, lc = side(h.left_hand)
        rw, rp, rc = side(h.right_hand)
        self.client.add_hands(timedelta_ns(h.tracking_timestamp), lw, rw, lp, rp, lc, rc)

    def on_vio(self, v):
        # FrontendOutput: the quality gate of projectaria_tools' own viewer.
        if enum_name(getattr(v, "status", "VALID")) != "VALID" or enum_name(getattr(v, "pose_quality", "GOOD")) != "GOOD":
            self.skipped["vio_not_good"] += 1
            return
        if not self._gravity_checked and getattr(v, "gravity_in_odometry", None) is not None:
            g = [float(c) for c in v.gravity_in_odometry]
            self._gravity_checked = True
            if not (abs(g[2]) > 0.9 * math.sqrt(sum(c * c for c in g)) and g[2] < 0):
                self.skipped["gravity_not_z"] += 1
                log(f"WARNING: gravity_in_odometry {g} is not -z: world_up 'z' is wrong for this session")
        T = v.transform_odometry_bodyimu @ v.transform_bodyimu_device
        # ASSUMPTION: capture_timestamp_ns is on the same device clock as the eye gaze and hands.
        self.client.add_pose(int(v.capture_timestamp_ns), matrix16(T))

    def on_calib(self, calib):
        # ASSUMPTION: a DeviceCalibration (streaming viewer sample) or its JSON (device_streaming.py).
        try:
            if isinstance(calib, str):
                from projectaria_tools.core.calibration import device_calibration_from_json_string
                calib = device_calibration_from_json_string(calib)
            self.T_device_cpf = matrix16(calib.get_transform_device_cpf())
        except Exception as e:  # no CPF for this device: the receiver's Gen 1 default is used
            log(f"no T_device_cpf from the calibration ({e})")
        self.calibrated.set()


def run_sdk(args, client, stop):
    import aria.sdk_gen2 as sdk_gen2
    import aria.stream_receiver as receiver

    cb = Gen2Callbacks(client)
    device = None
    if not args.receive_only:
        device_client = sdk_gen2.DeviceClient()
        device_client.set_client_config(sdk_gen2.DeviceClientConfig())  # first connected device
        device = device_client.connect()
        streaming_config = sdk_gen2.HttpStreamingConfig()
        streaming_config.profile_name = args.profile
        device.set_streaming_config(streaming_config)
        device.start_streaming()
    server_config = sdk_gen2.HttpServerConfig()
    server_config.address = args.address
    server_config.port = args.port
    rx = receiver.StreamReceiver(enable_image_decoding=False, enable_raw_stream=False)
    rx.set_server_config(server_config)
    for setter, size in (("set_eye_gaze_queue_size", 10), ("set_hand_pose_queue_size", 10), ("set_vio_queue_size", 10)):
        if hasattr(rx, setter):  # small queues: live, not complete
            getattr(rx, setter)(size)
    rx.register_device_calib_callback(cb.on_calib)
    rx.register_eye_gaze_callback(cb.on_eye_gaze)
    rx.register_hand_pose_callback(cb.on_hand_pose)
    rx.register_vio_callback(cb.on_vio)
    rx.start_server()
    try:
        # hello carries T_device_cpf, so wait a little for the calibration (samples buffer meanwhile).
        if not cb.calibrated.wait(args.calib_timeout):
            log(f"no calibration within {args.calib_timeout} s: hello without T_device_cpf")
        client.start(cb.T_device_cpf)
        while not stop.wait(1.0):
            pass
    finally:
        if device is not None:
            device.stop_streaming()
        if hasattr(rx, "stop_server"):
            rx.stop_server()
        log(f"skipped: {cb.skipped}")


def run_simulated(seconds, client, stop):
    """Synthetic Gen 2 rates (gaze 30 Hz, VIO 10 Hz, hands 10 Hz) through the same client."""
    client.start(None)
    t0 = time.monotonic_ns()
    k = 0
    while not stop.is_set() and (time.monotonic_ns() - t0) < seconds * 1e9:
        t = t0 + k * 33_333_333
        if k % 3 == 0:
            a = 0.3 * math.sin(k / 30)
            client.add_pose(t, [math.cos(a), -math.sin(a), 0, 0.1 * k / 30,
                                math.sin(a), math.cos(a), 0, 0, 0, 0, 1, 1.6, 0, 0, 0, 1])
            client.add_hands(t, [0.2, -0.3, 0.3], [-0.2, -0.3, 0.3], None, None, 1.0, 0.0 if k % 30 < 15 else 1.0)
        client.add_gaze(t, 0.1 * math.sin(k / 10), -0.2, 0.8 if k % 2 else 0)
        k += 1
        time.sleep(max(0.0, (t0 + k * 33_333_333 - time.monotonic_ns()) * 1e-9))


def main(argv=None):
    ap = argparse.ArgumentParser(description="Aria Gen 2 streaming -> primereach live protocol")
    ap.add_argument("--to", required=True, help="receiver endpoint, e.g. tcp://127.0.0.1:5555")
    ap.add_argument("--stream", default=f"aria-gen2-{time.strftime('%Y%m%d-%H%M%S')}", help="stream id of this session")
    ap.add_argument("--dataset", default="live")
    ap.add_argument("--profile", default="profile9", help="streaming profile with the machine-perception streams")
    ap.add_argument("--receive-only", action="store_true", help="do not start streaming on the device (started elsewhere)")
    ap.add_argument("--address", default="0.0.0.0", help="where the SDK's receiver listens for the glasses")
    ap.add_argument("--port", type=int, default=6768)
    ap.add_argument("--calib-timeout", type=float, default=5.0)
    ap.add_argument("--batch-ms", type=float, default=100.0)
    ap.add_argument("--simulate", type=float, metavar="SECONDS", help="no SDK: send synthetic data for SECONDS")
    ap.add_argument("--curve-key", help="CURVE: this bridge's key pair, NAME.key (primereach keys generate)")
    ap.add_argument("--curve-server", help="CURVE: the receiver's public key, NAME.pub")
    a = ap.parse_args(argv)

    stop = threading.Event()
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: stop.set())
    client = LiveClient(a.to, a.stream, dataset=a.dataset, batch_ms=a.batch_ms, curve_key=a.curve_key,
                        curve_server=a.curve_server)
    try:
        if a.simulate is not None:
            run_simulated(a.simulate, client, stop)
        else:
            run_sdk(a, client, stop)
    finally:
        client.close()
        log(f"{a.stream}: {client.counts}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
