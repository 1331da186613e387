#!/usr/bin/env python3
"""Check that safetensors files load with nothing but json and numpy (and with the
`safetensors` package, when it is installed), and print their tensors and metadata.

    python3 scripts/check_safetensors.py runs/a/last.safetensors [more files...]

Exits 1 if a file is malformed (bad header length, overlapping or uncovered offsets, a size
that disagrees with its shape) or if the `safetensors` package reads different bytes.
"""
import json
import struct
import sys

import numpy as np

DTYPES = {"F64": "<f8", "F32": "<f4", "F16": "<f2", "I64": "<i8", "I32": "<i4",
          "I16": "<i2", "I8": "i1", "U8": "u1", "BOOL": "?"}


def load_plain(path):
    """Parses a file with json + numpy only; returns ({name: array}, metadata)."""
    with open(path, "rb") as f:
        blob = f.read()
    if len(blob) < 8:
        raise ValueError(f"{path}: shorter than 8 bytes")
    (n,) = struct.unpack("<Q", blob[:8])
    if 8 + n > len(blob):
        raise ValueError(f"{path}: header length {n} exceeds the file")
    header = json.loads(blob[8:8 + n].decode("utf-8"))
    data = blob[8 + n:]
    metadata = header.pop("__metadata__", {})
    tensors, spans = {}, []
    for name, info in header.items():
        dtype = np.dtype(DTYPES[info["dtype"]])
        begin, end = info["data_offsets"]
        count = int(np.prod(info["shape"], dtype=np.int64))
        if count * dtype.itemsize != end - begin:
            raise ValueError(f"{path}: tensor {name}: shape {info['shape']} does not fit offsets")
        tensors[name] = np.frombuffer(data[begin:end], dtype=dtype).reshape(info["shape"])
        spans.append((begin, end, name))
    cursor = 0
    for begin, end, name in sorted(spans):
        if begin != cursor:
            raise ValueError(f"{path}: tensor {name}: offsets overlap or leave a hole at {cursor}")
        cursor = end
    if cursor != len(data):
        raise ValueError(f"{path}: {len(data) - cursor} trailing bytes")
    return tensors, metadata


def main(paths):
    try:
        from safetensors.numpy import load_file
    except ImportError:
        load_file = None
        print("note: the safetensors package is not installed; checked with json+numpy only")
    ok = True
    for path in paths:
        try:
            tensors, metadata = load_plain(path)
        except (ValueError, KeyError, json.JSONDecodeError) as e:
            print(f"FAIL {e}")
            ok = False
            continue
        print(f"{path}: {len(tensors)} tensors")
        for key, value in sorted(metadata.items()):
            shown = value if len(value) <= 100 else value[:97] + "..."
            print(f"  meta {key} = {shown}")
        for name, a in sorted(tensors.items()):
            stats = f" min {a.min():.6g} max {a.max():.6g}" if a.size and a.dtype.kind == "f" else ""
            print(f"  {name} {a.dtype} {list(a.shape)}{stats}")
        if load_file is not None:
            reference = load_file(path)
            if sorted(reference) != sorted(tensors):
                print(f"FAIL {path}: the safetensors package sees other names")
                ok = False
            for name, a in tensors.items():
                b = reference.get(name)
                if b is None or b.shape != a.shape or b.tobytes() != a.tobytes():
                    print(f"FAIL {path}: tensor {name} differs under the safetensors package")
                    ok = False
            if ok:
                print(f"  safetensors package: same {len(reference)} tensors, same bytes")
    return 0 if ok else 1


if __name__ == "__main__":
    if len(sys.argv) < 2:
        print(__doc__)
        sys.exit(2)
    sys.exit(main(sys.argv[1:]))
