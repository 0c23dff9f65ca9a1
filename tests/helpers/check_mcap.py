#!/usr/bin/env python3
"""Checks an MCAP written by `ref-dataset publish` against the dataset folder it came from,
with an MCAP reader independent of the Rust code (the PyPI package `mcap`).

Usage: python3 tests/helpers/check_mcap.py FILE.mcap DATASET_DIR

Reads the summary and every message with CRCs checked, JSON-decodes every message and then:
- every foxglove.CompressedImage holds, byte for byte, the dataset file its `message_id`
  names, and every colour PNG of each camera folder is on that camera's image topic;
- every foxglove.CameraCalibration matches DATASET_DIR/T/intrinsics.json (width, height, K;
  Foxglove puts pixel centres at integers, the dataset at integer + 0.5, so K's cx, cy are the
  dataset's minus 0.5);
- every foxglove.RawImage holds step * height bytes, and the first one of the file equals
  its depth file pixel for pixel (16-bit PNG decoded here with zlib, or .npy);
- message timestamps equal their log times, sequence numbers count each channel from 0,
  message counts match the statistics;
- the attachments include manifest.json (equal, as JSON, to DATASET_DIR/manifest.json when
  that file exists) and each attached dataset file equals the file in DATASET_DIR;
- a `dataset_card` metadata record with markdown, name, tool and scene_hash exists.

Prints one JSON line of counts and exits 0; otherwise prints the problems and exits 1
(2 for bad usage or a missing `mcap` package). Needs only Python 3 and `pip install mcap`.
"""

import base64
import json
import os
import struct
import sys
import zlib

MAX_PROBLEMS = 20


def decode_png_gray16(data):
    """(width, height, list of u16) of a 16-bit greyscale, non-interlaced PNG."""
    if data[:8] != b"\x89PNG\r\n\x1a\n":
        raise ValueError("not a PNG")
    pos, idat, header = 8, [], None
    while pos < len(data):
        (length,) = struct.unpack(">I", data[pos : pos + 4])
        kind = data[pos + 4 : pos + 8]
        body = data[pos + 8 : pos + 8 + length]
        pos += 12 + length
        if kind == b"IHDR":
            header = struct.unpack(">IIBBBBB", body)
        elif kind == b"IDAT":
            idat.append(body)
        elif kind == b"IEND":
            break
    if header is None:
        raise ValueError("no IHDR chunk")
    width, height, depth, colour, _, _, interlace = header
    if depth != 16 or colour != 0 or interlace != 0:
        raise ValueError(f"bit depth {depth}, colour type {colour}, interlace {interlace}: not 16-bit grey")
    raw = zlib.decompress(b"".join(idat))
    bpp, stride = 2, width * 2
    prev = bytearray(stride)
    values = []
    for y in range(height):
        start = y * (stride + 1)
        kind = raw[start]
        line = bytearray(raw[start + 1 : start + 1 + stride])
        for i in range(stride):
            a = line[i - bpp] if i >= bpp else 0
            b = prev[i]
            c = prev[i - bpp] if i >= bpp else 0
            if kind == 1:
                line[i] = (line[i] + a) & 0xFF
            elif kind == 2:
                line[i] = (line[i] + b) & 0xFF
            elif kind == 3:
                line[i] = (line[i] + (a + b) // 2) & 0xFF
            elif kind == 4:
                p = a + b - c
                pa, pb, pc = abs(p - a), abs(p - b), abs(p - c)
                pred = a if pa <= pb and pa <= pc else (b if pb <= pc else c)
                line[i] = (line[i] + pred) & 0xFF
            elif kind != 0:
                raise ValueError(f"row {y}: unknown filter {kind}")
        values.extend(struct.unpack(f">{width}H", bytes(line)))
        prev = line
    return width, height, values


def npy_payload(data):
    """The float32 data bytes of a `.npy` file written by ref-dataset."""
    if data[:8] != b"\x93NUMPY\x01\x00":
        raise ValueError("not a version 1.0 .npy file")
    (length,) = struct.unpack("<H", data[8:10])
    return data[10 + length :]


class Checker:
    def __init__(self, dataset_dir):
        self.dir = dataset_dir
        self.problems = []
        self.intrinsics = {}

    def problem(self, text):
        self.problems.append(text)

    def read(self, rel):
        with open(os.path.join(self.dir, rel), "rb") as f:
            return f.read()

    def camera_intrinsics(self, trajectory, camera):
        if trajectory not in self.intrinsics:
            try:
                self.intrinsics[trajectory] = json.loads(self.read(f"{trajectory}/intrinsics.json"))
            except (OSError, ValueError) as e:
                self.problem(f"{trajectory}/intrinsics.json: {e}")
                self.intrinsics[trajectory] = {"cameras": {}}
        return self.intrinsics[trajectory]["cameras"].get(camera)


def check(path, dataset_dir):
    try:
        from mcap.reader import make_reader
    except ImportError:
        print("check_mcap: needs the PyPI package mcap (pip install mcap)", file=sys.stderr)
        sys.exit(2)
    c = Checker(dataset_dir)
    counts = {"images": 0, "calibrations": 0, "depth": 0, "depth_compared": 0}
    with open(path, "rb") as f:
        reader = make_reader(f, validate_crcs=True)
        summary = reader.get_summary()
        if summary is None or summary.statistics is None:
            return c.problems + ["no summary or statistics"], counts, None
        stats = summary.statistics
        per_channel, images_on = {}, {}
        depth_compared = False
        for schema, channel, message in reader.iter_messages(log_time_order=False):
            seq = per_channel.get(channel.id, 0)
            per_channel[channel.id] = seq + 1
            where = f"{channel.topic} message {message.sequence}"
            if message.sequence != seq:
                c.problem(f"{where}: sequence number, expected {seq}")
            try:
                msg = json.loads(message.data)
            except ValueError as e:
                c.problem(f"{where}: not JSON: {e}")
                continue
            ts = msg.get("timestamp")
            if ts is not None and ts["sec"] * 1_000_000_000 + ts["nsec"] != message.log_time:
                c.problem(f"{where}: timestamp {ts} is not the log time {message.log_time}")
            name = schema.name if schema else ""
            traj, cam = channel.metadata.get("trajectory"), channel.metadata.get("camera")
            if name == "foxglove.CompressedImage":
                counts["images"] += 1
                rel = msg.get("message_id")
                if not rel:
                    c.problem(f"{where}: no message_id naming its file")
                    continue
                images_on.setdefault(channel.id, set()).add(rel)
                try:
                    expected = c.read(rel)
                except OSError as e:
                    c.problem(f"{where}: {rel}: {e}")
                    continue
                if base64.b64decode(msg["data"]) != expected:
                    c.problem(f"{where}: bytes differ from {rel}")
                if msg.get("format") != "png" or msg.get("frame_id") != f"{traj}/{cam}":
                    c.problem(f"{where}: format {msg.get('format')}, frame {msg.get('frame_id')}")
            elif name == "foxglove.CameraCalibration":
                counts["calibrations"] += 1
                intr = c.camera_intrinsics(traj, cam)
                if intr is None:
                    c.problem(f"{where}: camera {cam} not in {traj}/intrinsics.json")
                    continue
                k = [intr["fx_px"], 0.0, intr["cx_px"] - 0.5, 0.0, intr["fy_px"], intr["cy_px"] - 0.5, 0.0, 0.0, 1.0]
                if (msg["width"], msg["height"]) != (intr["width"], intr["height"]):
                    c.problem(f"{where}: size {msg['width']}x{msg['height']}, intrinsics.json says otherwise")
                if any(abs(a - b) > 1e-9 * max(1.0, abs(b)) for a, b in zip(msg["K"], k)) or len(msg["K"]) != 9:
                    c.problem(f"{where}: K {msg['K']} is not {k}")
            elif name == "foxglove.RawImage":
                counts["depth"] += 1
                data = base64.b64decode(msg["data"])
                if len(data) != msg["step"] * msg["height"]:
                    c.problem(f"{where}: {len(data)} bytes for step {msg['step']} x height {msg['height']}")
                    continue
                if not depth_compared:
                    depth_compared = True
                    rel = msg.get("message_id", "")
                    try:
                        stored = c.read(rel)
                        if rel.endswith(".png"):
                            w, h, values = decode_png_gray16(stored)
                            same = (w, h) == (msg["width"], msg["height"]) and msg["encoding"] in ("16UC1", "mono16")
                            same = same and list(struct.unpack(f"<{w * h}H", data)) == values
                        else:
                            same = npy_payload(stored) == data and msg["encoding"] == "32FC1"
                        counts["depth_compared"] += 1
                        if not same:
                            c.problem(f"{where}: pixels differ from {rel}")
                    except (OSError, ValueError, struct.error) as e:
                        c.problem(f"{where}: {rel}: {e}")
        for cid, ch in summary.channels.items():
            if per_channel.get(cid, 0) != stats.channel_message_counts.get(cid, 0):
                c.problem(f"{ch.topic}: {per_channel.get(cid, 0)} messages, statistics say "
                          f"{stats.channel_message_counts.get(cid, 0)}")
            schema = summary.schemas.get(ch.schema_id)
            if schema is not None and schema.name == "foxglove.CompressedImage":
                folder = os.path.join(dataset_dir, ch.metadata.get("trajectory", ""), ch.metadata.get("camera", ""))
                on_disk = {f"{ch.metadata['trajectory']}/{ch.metadata['camera']}/{n}"
                           for n in os.listdir(folder) if n.endswith(".png")} if os.path.isdir(folder) else set()
                missing = sorted(on_disk - images_on.get(cid, set()))
                if missing or not on_disk:
                    c.problem(f"{ch.topic}: {len(missing)} of {len(on_disk)} PNGs of {folder} missing: {missing[:5]}")
        if sum(per_channel.values()) != stats.message_count:
            c.problem(f"{sum(per_channel.values())} messages, statistics say {stats.message_count}")

        attachments = {}
        for a in reader.iter_attachments():
            attachments[a.name] = a.data
        if "manifest.json" not in attachments:
            c.problem("no manifest.json attachment")
        for name, data in attachments.items():
            on_disk = os.path.join(dataset_dir, name)
            if not os.path.exists(on_disk):
                continue
            with open(on_disk, "rb") as f:
                stored = f.read()
            if name == "manifest.json":
                if json.loads(data) != json.loads(stored):
                    c.problem("attached manifest.json differs from the dataset's")
            elif data != stored:
                c.problem(f"attachment {name} differs from the dataset's file")
        cards = [m for m in reader.iter_metadata() if m.name == "dataset_card"]
        if not cards:
            c.problem("no dataset_card metadata")
        elif not all(k in cards[0].metadata for k in ("markdown", "name", "tool", "scene_hash")):
            c.problem(f"dataset_card metadata has only {sorted(cards[0].metadata)}")
        if counts["depth"] and not counts["depth_compared"]:
            c.problem("no depth image could be compared with its file")
        result = {
            "messages": stats.message_count,
            "channels": len(summary.channels),
            "attachments": len(attachments),
            **counts,
        }
    return c.problems, counts, result


def main(argv):
    if len(argv) != 3:
        print(next(line for line in __doc__.splitlines() if line.startswith("Usage:")), file=sys.stderr)
        return 2
    try:
        problems, _, result = check(argv[1], argv[2])
    except Exception as e:  # a reader error (bad CRC, truncated file) is a damaged file
        problems, result = [f"{type(e).__name__}: {e}"], None
    if problems:
        for p in problems[:MAX_PROBLEMS]:
            print(f"check_mcap: {argv[1]}: {p}", file=sys.stderr)
        if len(problems) > MAX_PROBLEMS:
            print(f"check_mcap: and {len(problems) - MAX_PROBLEMS} more problems", file=sys.stderr)
        return 1
    print(json.dumps({"ok": True, "file": argv[1], **result}))
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv))
