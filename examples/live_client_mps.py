#!/usr/bin/env python3
"""Streams an Aria MPS folder to a primereach live receiver (../shared/spec/live-protocol.md).

A client of the live protocol that needs nothing but ZeroMQ and msgpack (Debian: python3-zmq
python3-msgpack). It sends what `primereach replay --format mps FOLDER` sends — the same samples,
the same values bit for bit, the same batches, the same seq numbers — so a test can check that the
two are curated alike:

    primereach live --listen tcp://127.0.0.1:5555 ... &
    examples/live_client_mps.py ../shared/data/aria/mps_sample --to tcp://127.0.0.1:5555 --speed 4
    # from another machine, with CURVE keys (primereach keys generate; README "Security between machines"):
    #   ... --to tcp://RECEIVER:5555 --curve-key keys/headset.key --curve-server keys/recv.pub

What it reads, exactly as nodes/mps_reader.cpp and nodes/readers/aria_csv.cpp read it:
  pose   trajectory/closed_loop_trajectory.csv (or slam/, or the folder itself):
         tracking_timestamp_us (µs → ns), t{x,y,z}_world_device, q{x,y,z,w}_world_device
         (x, y, z, w order in the file; normalised; rows with |q| outside [0.9, 1.1] skipped)
  gaze   the first of eye_gaze/personalized_eye_gaze.csv, general_eye_gaze.csv,
         generalized_eye_gaze.csv, eyegaze.csv (or --gaze FILE): yaw_rads_cpf / pitch_rads_cpf, or
         the vergence schema's left/right_yaw_rads_cpf combined as atan((tan l + tan r) / 2);
         depth_m (empty or 0 = unknown → NaN); rows with |yaw| or |pitch| >= π/2 skipped
  hands  hand_tracking/wrist_and_palm_poses.csv: t{x,y,z}_{left,right}_{wrist,palm}_device (device
         frame), a hand tracked when its confidence > 0 and its wrist is not (0, 0, 0)
Rows that do not parse, and rows whose timestamp does not increase, are skipped (counted), as the
C++ reader does; after 1000 bad rows the rest of a file is skipped.

Messages: hello (seq 0), then per type batches of --batch-ms of device time on a grid starting at
the first sample of any file, sent in order of their last sample's time (ties: pose, gaze, hands),
paced: a batch goes at wall t0 + (t_last − t_first)/speed (device-time gaps longer than --max-gap
are played that long), then bye. Every send is ZMQ_DONTWAIT: a full queue is counted, never waited
for. Memory holds one batch period of samples: files are read row by row.
"""

import argparse
import heapq
import json
import math
import os
import re
import signal
import sys
import time

import msgpack
import zmq

PROTOCOL_VERSION = 1

# T_device_cpf as `primereach replay` sends it for an MPS folder: the Gen 1 CAD value
# (nodes/algo/aria.cpp, re-orthonormalised there) as the row-major 4×4 that encode() writes.
T_DEVICE_CPF = [
    -0.0318600612199873, -0.9986295338645488, -0.041520965698463086, 0.004953,
    0.7933534032842815, 7.110351252226366e-08, -0.6087613469145714, -0.049148,
    0.6079270630563398, -0.05233597322558575, 0.792266137046273, -0.049185,
    0.0, 0.0, 0.0, 1.0,
]

KIND_ORDER = {"pose": 0, "gaze": 1, "hands": 2}  # tie-break of equal last-sample times
MAX_BAD_ROWS = 1000
MAX_BATCH_SAMPLES = 4096


def log(msg):
    print(f"[live_client_mps] {msg}", file=sys.stderr, flush=True)


# ----------------------------------------------------------------------------- parsing like C++

_FLOAT_RE = re.compile(r"-?(\d+\.?\d*|\.\d+)([eE][-+]?\d+)?$")
_INT_RE = re.compile(r"-?\d+$")


class BadRow(Exception):
    pass


def parse_real(field):
    """nodes/io/csv.cpp parse_double: spaces/tabs trimmed, one leading '+', finite numbers only."""
    s = field.strip(" \t\r")
    if s.startswith("+"):
        s = s[1:]
        if s.startswith("-"):
            raise BadRow(f"not a finite number '{field}'")
    if not _FLOAT_RE.match(s):
        raise BadRow(f"not a finite number '{field}'")
    v = float(s)
    if not math.isfinite(v):
        raise BadRow(f"not a finite number '{field}'")
    return v


def parse_int(field):
    """parse_int64: spaces (and a trailing '\\r') trimmed, an optional '-', digits, int64 range."""
    s = field.strip(" \r")
    if not _INT_RE.match(s):
        raise BadRow(f"not an integer '{field}'")
    v = int(s)
    if not -(2**63) <= v < 2**63:
        raise BadRow(f"integer out of range '{field}'")
    return v


def read_csv(path):
    """Yields (line number, fields) of a CSV file as CsvChunker/CsvRow split it; header first."""
    with open(path, "rb") as f:
        header = None
        for line_no, raw in enumerate(f, start=1):
            line = raw.decode("utf-8", errors="replace")
            if line.endswith("\n"):
                line = line[:-1]
            if line.endswith("\r"):
                line = line[:-1]
            if not line:
                continue
            if header is None:
                names = line.split(",")
                if names[0].startswith("\ufeff"):
                    names[0] = names[0][1:]
                header = [n.rstrip(" \r").lstrip(" ") for n in names]
                yield 0, header
                continue
            yield line_no, line.split(",")
        if header is None:
            raise ValueError(f"{path}:1: file is empty (no header line)")


class CsvSamples:
    """Time-ordered samples of one CSV file: bad rows and non-increasing timestamps skipped."""

    def __init__(self, path, kind, make):
        self.path, self.kind = path, kind
        self.rows = read_csv(path)
        _, self.header = next(self.rows)
        self.col = {n: i for i, n in reversed(list(enumerate(self.header)))}  # first match wins
        self.make = make(self)  # row → (t_ns, payload) or None
        self.bad = 0

    def need(self, name):
        if name not in self.col:
            raise ValueError(f"{self.path}:1: missing column '{name}'")
        return self.col[name]

    def has(self, name):
        return self.col.get(name, -1)

    def __iter__(self):
        last = None
        for line_no, fields in self.rows:
            if self.bad >= MAX_BAD_ROWS:
                log(f"{self.path}: too many bad rows, rest of file skipped")
                return
            try:
                if len(fields) != len(self.header):
                    raise BadRow(f"expected {len(self.header)} fields, got {len(fields)}")
                sample = self.make(fields)
            except BadRow as e:
                self.bad += 1
                log(f"{self.path}:{line_no}: {e}")
                continue
            if sample is None:
                continue
            t = sample[0]
            if last is not None and t <= last:
                self.bad += 1
                why = "duplicate timestamp" if t == last else "timestamp goes backwards"
                log(f"{self.path}:{line_no}: {why}, row skipped")
                continue
            last = t
            yield t, KIND_ORDER[self.kind], self.kind, sample


def eigen_quat_norm(x, y, z, w):
    # Eigen's SSE2 reduction of the coefficients (x, y, z, w): (x² + z²) + (y² + w²).
    return math.sqrt((x * x + z * z) + (y * y + w * w))


def rotation_matrix(x, y, z, w):
    """Eigen's QuaternionBase::toRotationMatrix, operation for operation (bit-identical)."""
    tx, ty, tz = 2.0 * x, 2.0 * y, 2.0 * z
    twx, twy, twz = tx * w, ty * w, tz * w
    txx, txy, txz = tx * x, ty * x, tz * x
    tyy, tyz, tzz = ty * y, tz * y, tz * z
    return [
        [1.0 - (tyy + tzz), txy - twz, txz + twy],
        [txy + twz, 1.0 - (txx + tzz), tyz - twx],
        [txz - twy, tyz + twx, 1.0 - (txx + tyy)],
    ]


def trajectory_rows(src):
    ts = src.need("tracking_timestamp_us")
    t_cols = [src.need(f"t{a}_world_device") for a in "xyz"]
    q_cols = [src.need(f"q{a}_world_device") for a in "xyzw"]

    def make(f):
        t = parse_int(f[ts]) * 1000
        tx, ty, tz = (parse_real(f[c]) for c in t_cols)
        qx, qy, qz, qw = (parse_real(f[c]) for c in q_cols)
        n = eigen_quat_norm(qx, qy, qz, qw)
        if n < 0.9 or n > 1.1:
            raise BadRow(f"quaternion norm {n:.4f} is not 1")
        qx, qy, qz, qw = qx / n, qy / n, qz / n, qw / n
        r = rotation_matrix(qx, qy, qz, qw)
        m = r[0] + [tx] + r[1] + [ty] + r[2] + [tz] + [0.0, 0.0, 0.0, 1.0]
        return (t, m)

    return make


def gaze_rows(src):
    ts = src.need("tracking_timestamp_us")
    yaw, lyaw, ryaw = src.has("yaw_rads_cpf"), src.has("left_yaw_rads_cpf"), src.has("right_yaw_rads_cpf")
    pitch = src.need("pitch_rads_cpf")
    depth = src.has("depth_m")
    if yaw < 0 and not (lyaw >= 0 and ryaw >= 0):
        raise ValueError(f"{src.path}:1: eye gaze header has neither yaw_rads_cpf nor left/right_yaw_rads_cpf")

    def make(f):
        t = parse_int(f[ts]) * 1000
        if yaw >= 0:
            y = parse_real(f[yaw])
        else:
            y = math.atan(0.5 * (math.tan(parse_real(f[lyaw])) + math.tan(parse_real(f[ryaw]))))
        p = parse_real(f[pitch])
        if abs(y) >= math.pi / 2 or abs(p) >= math.pi / 2:
            raise BadRow(f"gaze angle out of range (yaw {y}, pitch {p})")
        d = 0.0 if depth < 0 or f[depth] == "" else parse_real(f[depth])
        # The reader keeps a unit direction normalize(tan y, tan p, 1) (Eigen: (x² + y²) + z²)
        # and encode() sends atan2 of it: the same operations give the same bits.
        vx, vy, vz = math.tan(y), math.tan(p), 1.0
        n = math.sqrt((vx * vx + vy * vy) + vz * vz)
        vx, vy, vz = vx / n, vy / n, vz / n
        return (t, math.atan2(vx, vz), math.atan2(vy, vz), d if d > 0 else math.nan)

    return make


def hand_rows(src):
    ts = src.need("tracking_timestamp_us")
    lc, rc = src.need("left_tracking_confidence"), src.need("right_tracking_confidence")
    cols = {(side, part): [src.need(f"t{a}_{side}_{part}_device") for a in "xyz"]
            for side in ("left", "right") for part in ("wrist", "palm")}

    def make(f):
        t = parse_int(f[ts]) * 1000
        v = {k: [parse_real(f[c]) for c in cs] for k, cs in cols.items()}
        lconf, rconf = parse_real(f[lc]), parse_real(f[rc])
        zero = lambda p: all(abs(c) <= 1e-12 for c in p)  # Eigen isZero()
        left_ok = lconf > 0 and not zero(v[("left", "wrist")])
        right_ok = rconf > 0 and not zero(v[("right", "wrist")])
        return (t, v[("left", "wrist")], v[("right", "wrist")], v[("left", "palm")], v[("right", "palm")],
                1.0 if left_ok else 0.0, 1.0 if right_ok else 0.0)

    return make


def first_existing(folder, names):
    for n in names:
        p = os.path.join(folder, n)
        if os.path.exists(p):
            return p
    return None


# ----------------------------------------------------------------------------- messages

def sanitise_stream_id(rec_id):
    s = "".join(c if (c.isascii() and c.isalnum()) or c in "._-" else "_" for c in rec_id.encode("utf-8").decode("latin-1"))
    s = s[:128]
    return s or "stream"


def wire(x):
    """A float as msgpack-c's pack_double writes it (an integral value as an int), so that the
    bytes match `primereach replay`'s too; receivers take ints and floats alike."""
    if x == x and x.is_integer() and -(2**63) <= x < 2**64:
        return int(x)
    return x


def floats(values):
    return [wire(v) for v in values]


def batch_message(stream, seq, kind, samples):
    m = {"v": PROTOCOL_VERSION, "stream": stream, "seq": seq, "type": kind, "t_ns": [s[0] for s in samples]}
    if kind == "pose":
        m["T_world_device"] = floats(v for s in samples for v in s[1])
    elif kind == "gaze":
        m["yaw_rad"] = floats(s[1] for s in samples)
        m["pitch_rad"] = floats(s[2] for s in samples)
        m["depth_m"] = floats(s[3] for s in samples)
    elif kind == "hands":
        for i, key in enumerate(("left_wrist", "right_wrist", "left_palm", "right_palm"), start=1):
            m[key] = floats(v for s in samples for v in s[i])
        m["left_conf"] = floats(s[5] for s in samples)
        m["right_conf"] = floats(s[6] for s in samples)
    return m


def plan(folder, stream, batch_ms, max_gap_s, gaze_file=None, dataset="mps", device="replay"):
    """Yields (pace_s, t_last or None, message map) in send order; lazily (bounded memory)."""
    traj = first_existing(folder, ["trajectory/closed_loop_trajectory.csv", "slam/closed_loop_trajectory.csv",
                                   "closed_loop_trajectory.csv"])
    gaze = os.path.join(folder, gaze_file) if gaze_file else first_existing(folder, [
        "eye_gaze/personalized_eye_gaze.csv", "eye_gaze/general_eye_gaze.csv",
        "eye_gaze/generalized_eye_gaze.csv", "eye_gaze/eyegaze.csv"])
    hands = first_existing(folder, ["hand_tracking/wrist_and_palm_poses.csv"])
    sources, has = [], []
    if traj:
        sources.append(CsvSamples(traj, "pose", trajectory_rows))
        has.append("pose")
    if gaze:
        sources.append(CsvSamples(gaze, "gaze", gaze_rows))
        has.append("gaze")
    if hands:
        sources.append(CsvSamples(hands, "hands", hand_rows))
        has.append("hands")

    seq = 0
    hello = {"v": PROTOCOL_VERSION, "stream": stream, "seq": seq, "type": "hello", "dataset": dataset,
             "device": device, "world_up": "z", "T_device_cpf": floats(T_DEVICE_CPF), "has": has}
    yield 0.0, None, hello
    seq += 1

    batch_ns = max(1, int(round(batch_ms * 1e6)))
    origin = None
    pending = {k: [] for k in KIND_ORDER}  # kind → samples not yet sent (one window or so)
    pace, paced_t = 0.0, None

    def flush(boundary):
        nonlocal seq, pace, paced_t
        out = []
        for kind, q in pending.items():
            i = 0
            while i < len(q) and (boundary is None or q[i][0] < boundary):
                w = (q[i][0] - origin) // batch_ns
                j = i
                while j < len(q) and (boundary is None or q[j][0] < boundary) and (q[j][0] - origin) // batch_ns == w \
                        and j - i < MAX_BATCH_SAMPLES:
                    j += 1
                out.append((q[j - 1][0], KIND_ORDER[kind], kind, q[i:j]))
                i = j
            del q[:i]
        out.sort(key=lambda m: (m[0], m[1]))
        for t_last, _, kind, samples in out:
            if paced_t is not None and t_last > paced_t:
                pace += min((t_last - paced_t) * 1e-9, max_gap_s)
            if paced_t is None or t_last > paced_t:
                paced_t = t_last
            msg = batch_message(stream, seq, kind, samples)
            seq += 1
            yield pace, t_last, msg

    flushed = None
    for t, _, kind, sample in heapq.merge(*sources, key=lambda s: (s[0], s[1])):
        if origin is None:
            origin = t
        # Every window before t's is complete: no later sample can fall into it.
        boundary = origin + ((t - origin) // batch_ns) * batch_ns
        if flushed is None or boundary > flushed:
            yield from flush(boundary)
            flushed = boundary
        pending[kind].append(sample)
    if origin is not None:
        yield from flush(None)
    yield pace, None, {"v": PROTOCOL_VERSION, "stream": stream, "seq": seq, "type": "bye"}
    for s in sources:
        if s.bad:
            log(f"{s.path}: {s.bad} rows skipped")


# ----------------------------------------------------------------------------- sending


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


class Sender:
    """A PUSH socket that never blocks: a send the queue cannot take is counted and dropped."""

    def __init__(self, endpoint, hwm=10000, linger_ms=5000, context=None, curve_key=None, curve_server=None):
        self.ctx = context or zmq.Context.instance()
        self.sock = self.ctx.socket(zmq.PUSH)
        self.sock.setsockopt(zmq.SNDHWM, hwm)
        self.sock.setsockopt(zmq.LINGER, linger_ms)
        use_curve(self.sock, curve_key, curve_server)
        self.sock.connect(endpoint)  # the receiver may come up later: messages queue meanwhile
        self.sent = 0
        self.could_not_send = 0
        self.samples = {}

    def send(self, msg, count_failure=True):
        try:
            self.sock.send(msgpack.packb(msg, use_bin_type=True), flags=zmq.DONTWAIT)
        except zmq.Again:
            if count_failure:
                self.could_not_send += 1
            return False
        self.sent += 1
        if "t_ns" in msg and isinstance(msg["t_ns"], list):
            self.samples[msg["type"]] = self.samples.get(msg["type"], 0) + len(msg["t_ns"])
        return True

    def send_bye(self, msg):
        for _ in range(100):  # up to a second: bye is what makes the receiver flush the stream
            if self.send(msg, count_failure=False):
                return True
            time.sleep(0.01)
        self.could_not_send += 1
        return False

    def close(self):
        self.sock.close()  # lingers: queued messages drain


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("folder", help="Aria MPS folder (trajectory/, eye_gaze/, hand_tracking/)")
    ap.add_argument("--to", required=True, help="receiver endpoint, e.g. tcp://127.0.0.1:5555")
    ap.add_argument("--speed", type=float, default=1.0, help="device seconds per wall second (0 = as fast as possible)")
    ap.add_argument("--stream", help="stream id (default: the folder name, sanitised as primereach replay does)")
    ap.add_argument("--gaze", help="gaze file inside the folder (as primereach replay --gaze)")
    ap.add_argument("--batch-ms", type=float, default=100.0, help="device time per batch")
    ap.add_argument("--max-gap", type=float, default=1.0, help="pacing: longer device-time gaps are played this long")
    ap.add_argument("--dataset", default="mps", help="hello's dataset")
    ap.add_argument("--device", default="replay", help="hello's device")
    ap.add_argument("--curve-key", help="CURVE: this client's key pair, NAME.key (primereach keys generate)")
    ap.add_argument("--curve-server", help="CURVE: the receiver's public key, NAME.pub")
    ap.add_argument("--hwm", type=int, default=10000)
    ap.add_argument("--linger-ms", type=int, default=5000)
    ap.add_argument("--report", help="write the counts as JSON")
    a = ap.parse_args(argv)
    if a.speed < 0 or a.batch_ms <= 0 or a.max_gap <= 0:
        ap.error("--speed must be >= 0, --batch-ms and --max-gap > 0")
    folder = a.folder
    if not os.path.isdir(folder):
        ap.error(f"{folder} is not a folder")
    stream = a.stream or sanitise_stream_id(os.path.basename(os.path.normpath(folder)))
    if not re.fullmatch(r"[A-Za-z0-9._-]{1,128}", stream):
        ap.error(f"--stream '{stream}': 1-128 characters of [A-Za-z0-9._-]")

    stop = {"now": False}
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: stop.__setitem__("now", True))

    sender = Sender(a.to, a.hwm, a.linger_ms, curve_key=a.curve_key, curve_server=a.curve_server)
    start = time.monotonic()
    next_seq = 0
    bye = None
    for pace, _t_last, msg in plan(folder, stream, a.batch_ms, a.max_gap, a.gaze, a.dataset, a.device):
        if msg["type"] == "bye":
            bye = msg
            break
        due = start + (pace / a.speed if a.speed > 0 else 0.0)
        while not stop["now"] and time.monotonic() < due:
            time.sleep(min(0.05, max(0.0, due - time.monotonic())))
        if stop["now"]:
            break
        sender.send(msg)
        next_seq = msg["seq"] + 1
    if bye is None:  # stopped: end the stream cleanly
        bye = {"v": PROTOCOL_VERSION, "stream": stream, "seq": next_seq, "type": "bye"}
    sender.send_bye(bye)
    sender.close()
    counts = {"stream": stream, "messages_sent": sender.sent, "could_not_send": sender.could_not_send,
              "samples_sent": sender.samples, "stopped": stop["now"], "wall_s": time.monotonic() - start}
    log(f"{stream}: {sender.sent} messages sent ({', '.join(f'{k} {v}' for k, v in sorted(sender.samples.items()))}), "
        f"{sender.could_not_send} could not send, {counts['wall_s']:.1f} s")
    if a.report:
        with open(a.report, "w") as f:
            json.dump(counts, f, indent=2)
    return 0


if __name__ == "__main__":
    sys.exit(main())
