#!/usr/bin/env python3
"""Writes the seed corpora under tests/fuzz/corpus/<target>/ (committed; rerun to regenerate).

Small valid inputs of every reader plus known-bad cases kept as regression seeds. Standard
library only."""
import json
import os
import struct
import zlib

src = os.path.normpath(os.path.join(os.path.dirname(os.path.abspath(__file__)), ".."))
corpus = os.path.join(src, "tests", "fuzz", "corpus")


def put(target, name, data):
    d = os.path.join(corpus, target)
    os.makedirs(d, exist_ok=True)
    if isinstance(data, str):
        data = data.encode()
    with open(os.path.join(d, name), "wb") as f:
        f.write(data)


# --- calib -----------------------------------------------------------------------------------
calib = open(os.path.join(src, "tests/data/kitti/training/calib/um_000000.txt")).read()
put("calib", "kitti_um_000000.txt", calib)
put("calib", "object_000000.txt", open(os.path.join(src, "tests/data/kitti/object_extra/training/calib/000000.txt")).read())
lines = calib.splitlines()
put("calib", "no_road.txt", "\n".join(l for l in lines if not l.startswith("Tr_cam_to_road")) + "\n")
put("calib", "bad_nan.txt", calib.replace("7.215377000000e+02", "nan", 1))       # known: nan accepted
put("calib", "bad_duplicate_key.txt", calib + lines[2] + "\n")                       # known: P2 twice
put("calib", "bad_short.txt", calib.replace(lines[2], " ".join(lines[2].split()[:-1])))
put("calib", "bad_inf.txt", calib.replace("7.215377000000e+02", "inf", 1))

# --- velodyne .bin ---------------------------------------------------------------------------
pts = [(1.0, 2.0, -1.5, 0.25), (10.5, -3.0, 0.2, 1.0), (0.0, 0.0, 0.0, 0.0)]
binary = b"".join(struct.pack("<4f", *p) for p in pts)
put("velodyne_bin", "three_points.bin", binary)
put("velodyne_bin", "empty.bin", b"")
put("velodyne_bin", "bad_17_bytes.bin", binary[:16] + b"\x00")
put("velodyne_bin", "nan_inf.bin", struct.pack("<4f", float("nan"), float("inf"), float("-inf"), 0.5))

# --- PCD -------------------------------------------------------------------------------------
def pcd_header(fields, sizes, types, n, data, version=True):
    h = "# .PCD v0.7 - Point Cloud Data file format\n" if version else ""
    if version:
        h += "VERSION 0.7\n"
    h += "FIELDS " + " ".join(fields) + "\n"
    h += "SIZE " + " ".join(map(str, sizes)) + "\n"
    h += "TYPE " + " ".join(types) + "\n"
    h += "COUNT " + " ".join("1" for _ in fields) + "\n"
    h += f"WIDTH {n}\nHEIGHT 1\nVIEWPOINT 0 0 0 1 0 0 0\nPOINTS {n}\nDATA {data}\n"
    return h.encode()

xyzi = ["x", "y", "z", "intensity"]
put("pcd", "ascii_xyzi.pcd", pcd_header(xyzi, [4] * 4, ["F"] * 4, 3, "ascii")
    + "".join(" ".join(repr(v) for v in p) + "\n" for p in pts).encode())
put("pcd", "ascii_xyz_old_header.pcd", pcd_header(xyzi[:3], [4] * 3, ["F"] * 3, 2, "ascii", version=False)
    + b"1 2 3\n4 5 6\n")
put("pcd", "binary_xyzi.pcd", pcd_header(xyzi, [4] * 4, ["F"] * 4, 3, "binary") + binary)
put("pcd", "binary_xyz.pcd", pcd_header(xyzi[:3], [4] * 3, ["F"] * 3, 3, "binary")
    + b"".join(struct.pack("<3f", *p[:3]) for p in pts))
put("pcd", "binary_double_extra_field.pcd",
    pcd_header(["rgb", "x", "y", "z", "intensity"], [4, 8, 8, 8, 8], ["U", "F", "F", "F", "F"], 2, "binary")
    + b"".join(struct.pack("<I4d", 7, *p) for p in pts[:2]))
put("pcd", "bad_compressed.pcd", pcd_header(xyzi, [4] * 4, ["F"] * 4, 3, "binary_compressed") + b"\x00" * 8)
# Known: a huge POINTS with nothing behind it (the reader must not allocate before checking the size).
put("pcd", "bad_points_2pow62.pcd", pcd_header(xyzi, [4] * 4, ["F"] * 4, 4611686018427387904, "binary"))
put("pcd", "bad_points_1e12.pcd", pcd_header(xyzi, [4] * 4, ["F"] * 4, 1000000000000, "binary"))
# Found here: "DATA binary" as the last line without its newline puts the body one past the end;
# bytes.size() - body wraps and the size check passes (ASan heap-buffer-overflow, pointcloud.cpp).
put("pcd", "bad_data_line_without_newline.pcd", b"FIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nPOINTS 1\nDATA binary")
put("pcd", "data_ascii_without_newline.pcd", b"FIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nPOINTS 1\nDATA ascii")
put("pcd", "bad_points_1e12_ascii.pcd", pcd_header(xyzi, [4] * 4, ["F"] * 4, 1000000000000, "ascii"))

# --- safetensors -----------------------------------------------------------------------------
def safetensors(entries, metadata=None):
    """entries: name -> (dtype, shape, raw bytes); packed in sorted order."""
    header, blob = {}, b""
    if metadata:
        header["__metadata__"] = metadata
    for name in sorted(entries):
        dtype, shape, raw = entries[name]
        header[name] = {"dtype": dtype, "shape": shape, "data_offsets": [len(blob), len(blob) + len(raw)]}
        blob += raw
    h = json.dumps(header, separators=(",", ":")).encode()
    h += b" " * (-len(h) % 8)
    return struct.pack("<Q", len(h)) + h + blob

f32 = lambda *v: struct.pack(f"<{len(v)}f", *v)
put("safetensors", "f32_two.safetensors", safetensors(
    {"conv.weight": ("F32", [2, 1, 1, 2], f32(1, 2, 3, 4)), "conv.bias": ("F32", [2], f32(0.5, -0.5))},
    {"format": "pt", "step": "7"}))
put("safetensors", "scalar_and_empty.safetensors", safetensors(
    {"s": ("F32", [], f32(3.0)), "e": ("F32", [0, 3], b"")}))
put("safetensors", "converted_dtypes.safetensors", safetensors({
    "f64": ("F64", [2], struct.pack("<2d", 1.5, -2.0)),
    "f16": ("F16", [2], struct.pack("<2H", 0x3C00, 0x7C00)),
    "bf16": ("BF16", [1], struct.pack("<H", 0x3F80)),
    "i64": ("I64", [1], struct.pack("<q", 16777216)),
    "i32": ("I32", [1], struct.pack("<i", -5)),
    "i16": ("I16", [1], struct.pack("<h", 300)),
    "i8": ("I8", [2], struct.pack("<2b", -1, 1)),
    "u8": ("U8", [1], b"\xff"),
    "b": ("BOOL", [2], b"\x00\x01")}))
put("safetensors", "empty_header.safetensors", safetensors({}))
put("safetensors", "bad_header_len.safetensors", struct.pack("<Q", 1 << 40) + b"{}")
put("safetensors", "bad_overlap.safetensors", struct.pack("<Q", 96) + json.dumps(
    {"a": {"dtype": "F32", "shape": [1], "data_offsets": [0, 4]},
     "b": {"dtype": "F32", "shape": [1], "data_offsets": [0, 4]}}, separators=(",", ":")).encode().ljust(96) + f32(1))

# --- config (CONFIG [NUL OVERRIDE ...], see fuzz_config.cpp) -----------------------------------
put("config", "empty_object.json", "{}")
put("config", "inherit_base.json", json.dumps({"base": "../base.json", "model": {"base": 4}}))
put("config", "inherit_parent_set.json", json.dumps({"base": "parent.json"}) + "\0model.depth=3\0train.lr=1e-3\0data.inputs=[\"rgb\",\"alt\"]")
put("config", "cycle.json", json.dumps({"base": "../cyc_a.json"}))
put("config", "bad_base.json", json.dumps({"base": "../bad.json"}))
put("config", "typo.json", json.dumps({"model": {"topologyy": "late"}}) + "\0model.bsae=3")
put("config", "set_errors.json", "{}\0model.base\0model.base.x=1\0train.epochs=many")
put("config", "grid.json", json.dumps({"base": "../base.json", "topologies": ["single", "early"],
                                      "inputs": [["rgb"], ["rgb", "adi"]], "set": {"train": {"epochs": 1}}}))
put("config", "configs_base.json", open(os.path.join(src, "configs/base.json")).read())
for name in sorted(os.listdir(os.path.join(src, "configs/demo"))):
    if name.endswith(".json"):
        text = open(os.path.join(src, "configs/demo", name)).read()
        if '"base"' not in text:  # the fixed layout has no configs/ folder to inherit from
            put("config", "demo_" + name, text)

# --- road GT PNG -----------------------------------------------------------------------------
def png(width, height, color_type, bit_depth, rows, palette=None):
    def chunk(kind, body):
        return struct.pack(">I", len(body)) + kind + body + struct.pack(">I", zlib.crc32(kind + body) & 0xFFFFFFFF)
    raw = b"".join(b"\x00" + r for r in rows)
    out = b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", struct.pack(">IIBBBBB", width, height, bit_depth, color_type, 0, 0, 0))
    if palette:
        out += chunk(b"PLTE", palette)
    return out + chunk(b"IDAT", zlib.compress(raw, 9)) + chunk(b"IEND", b"")

road, off, dont = bytes([255, 0, 255]), bytes([255, 0, 0]), bytes([0, 0, 0])  # RGB order in PNG
put("road_gt", "rgb_8x4.png", png(8, 4, 2, 8, [road * 4 + off * 3 + dont, off * 8, road * 8, dont * 8]))
put("road_gt", "rgba_4x2.png", png(4, 2, 6, 8, [(road + b"\xff") * 4, (off + b"\x80") * 4]))
put("road_gt", "rgb16_2x2.png", png(2, 2, 2, 16, [b"\xff\xff\x00\x00\xff\xff" * 2, b"\xff\xff\x00\x00\x00\x00" * 2]))
put("road_gt", "palette_4x1.png", png(4, 1, 3, 8, [b"\x00\x01\x02\x00"], palette=road + off + dont))
put("road_gt", "bad_gray_1channel_4x2.png", png(4, 2, 0, 8, [b"\x00\xff\x80\x01", b"\xff\xff\x00\x00"]))  # known
put("road_gt", "bad_truncated.png", png(8, 4, 2, 8, [road * 8] * 4)[:60])

# --- training cache (INDEX NUL SPLITS NUL SAMPLES, see fuzz_cache.cpp) -------------------------
def crc32c(data):
    crc = 0xFFFFFFFF
    for b in data:
        crc ^= b
        for _ in range(8):
            crc = (crc >> 1) ^ (0x82F63B78 if crc & 1 else 0)
    return crc ^ 0xFFFFFFFF

assert crc32c(b"123456789") == 0xE3069283

def cache_input(height=2, width=3, inputs=("alt",), channels=1, corrupt=None, index_edits=None):
    plane = height * width
    crc_offset = channels * plane * 4 + 2 * plane
    record_bytes = (crc_offset + 4 + 63) // 64 * 64
    frames = [("um_000000", True, 1), ("um_000001", False, 2), ("um_000002", False, 2)]
    samples, records = [], []
    for source, test, copies in frames:
        for copy in range(copies):
            sid = source if copy == 0 else "%s_c%02d" % (source, copy)
            samples.append({"id": sid, "source": source, "category": "um", "copy": copy, "test": test})
            n = len(records)
            body = b"".join(struct.pack("<f", 0.1 * (n + k)) for k in range(channels * plane))
            body += bytes((n + k) % 2 for k in range(plane)) + bytes([1]) * plane
            rec = body + struct.pack("<I", crc32c(body))
            records.append(rec + bytes(record_bytes - len(rec)))
    blob = bytearray(b"".join(records))
    if corrupt is not None:
        blob[corrupt] ^= 0xFF
    index = {"format": 4, "hash": "0000000000000000", "key": {}, "inputs": list(inputs),
             "channels": channels, "height": height, "width": width, "record_bytes": record_bytes,
             "road_offset": channels * plane * 4, "valid_offset": channels * plane * 4 + plane,
             "checksum": "crc32c", "crc_offset": crc_offset, "file_bytes": len(blob),
             "augment": {"mode": "offline", "copies": 2, "mirror": True, "elastic_alpha": 0.0,
                         "elastic_sigma": 4.0, "brightness": 0.0, "contrast": 0.0},
             "dataset": "", "samples": samples, "frames_without_lidar": []}
    index.update(index_edits or {})
    splits = {"seed": 0, "test": ["um_000000"], "trainval": ["um_000001", "um_000002"],
              "folds": [["um_000001"], ["um_000002"]], "train": ["um_000001"], "val": ["um_000002"]}
    return json.dumps(index).encode() + b"\0" + json.dumps(splits).encode() + b"\0" + bytes(blob)

put("cache", "alt_2x3.bin", cache_input())
put("cache", "rgb_adi_3x2.bin", cache_input(height=3, width=2, inputs=("rgb", "adi"), channels=4))
put("cache", "bad_flipped_byte.bin", cache_input(corrupt=70))
put("cache", "bad_road_offset.bin", cache_input(index_edits={"road_offset": 20}))
put("cache", "bad_record_bytes.bin", cache_input(index_edits={"record_bytes": 32}))
put("cache", "bad_format_3.bin", cache_input(index_edits={"format": 3}))
put("cache", "bad_channels.bin", cache_input(index_edits={"channels": 2}))
