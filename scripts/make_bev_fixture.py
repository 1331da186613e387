#!/usr/bin/env python3
"""The numpy reference of the BEV LiDAR grid (data/bev.h make_lidar_bev) on the real scan
tests/data/kitti um_000000, written once as tests/data/bev/um_000000_bev.json; the C++ test
(tests/test_data_bev.cpp) compares against it without Python.

Per grid (cell 0.05 m, the devkit's 400 x 800, and 0.25 m): the count of non-empty cells, per
channel the sum, min and max over the whole grid, and 150 sampled cells (100 non-empty, 50 empty;
numpy RandomState(0)) with every channel's value.

Usage: python3 scripts/make_bev_fixture.py [tests/data/kitti] [tests/data/bev/um_000000_bev.json]
"""
import json
import os
import sys

import numpy as np

CHANNELS = ["height_max", "height_min", "intensity", "density", "height_var", "empty"]


def read_calib(path):
    calib = {}
    with open(path) as f:
        for line in f:
            if ":" not in line:
                continue
            key, values = line.split(":", 1)
            calib[key.strip()] = np.array([float(v) for v in values.split()], dtype=np.float64)
    return calib


def padded(m34):
    out = np.eye(4)
    out[:3, :] = m34.reshape(3, 4)
    return out


def bev_grid(points, calib, cell):
    """points: N x 4 float32 (x, y, z, reflectance) in the velodyne frame."""
    to_road = padded(calib["Tr_cam_to_road"]) @ padded(calib["Tr_velo_to_cam"])
    homogeneous = np.concatenate([points[:, :3].astype(np.float64), np.ones((len(points), 1))], axis=1)
    road = homogeneous @ to_road.T
    x_min, x_max, z_min, z_max = -10.0, 10.0, 6.0, 46.0
    cols = int(round((x_max - x_min) / cell))
    rows = int(round((z_max - z_min) / cell))
    i = np.floor((road[:, 0] - x_min) / cell)
    j = np.floor((z_max - road[:, 2]) / cell)
    inside = (i >= 0) & (j >= 0) & (i < cols) & (j < rows)
    cell_index = (j[inside] * cols + i[inside]).astype(np.int64)
    height = -road[inside, 1]
    reflectance = points[inside, 3].astype(np.float64)
    n_cells = rows * cols
    count = np.bincount(cell_index, minlength=n_cells)
    filled = count > 0
    safe = np.maximum(count, 1)
    mean_h = np.bincount(cell_index, weights=height, minlength=n_cells) / safe
    var = np.bincount(cell_index, weights=(height - mean_h[cell_index]) ** 2, minlength=n_cells) / safe
    max_h = np.full(n_cells, -np.inf)
    np.maximum.at(max_h, cell_index, height)
    min_h = np.full(n_cells, np.inf)
    np.minimum.at(min_h, cell_index, height)
    maps = {
        "height_max": np.where(filled, max_h, 0.0),
        "height_min": np.where(filled, min_h, 0.0),
        "intensity": np.bincount(cell_index, weights=reflectance, minlength=n_cells) / safe,
        "density": np.log1p(count.astype(np.float64)),
        "height_var": np.where(filled, var, 0.0),
        "empty": (~filled).astype(np.float64),
    }
    maps = {k: v.astype(np.float32).reshape(rows, cols) for k, v in maps.items()}
    return rows, cols, maps


def describe(rows, cols, maps, cell):
    rng = np.random.RandomState(0)
    empty = maps["empty"].ravel() > 0
    filled_cells = np.flatnonzero(~empty)
    empty_cells = np.flatnonzero(empty)
    chosen = np.concatenate([rng.choice(filled_cells, 100, replace=False), rng.choice(empty_cells, 50, replace=False)])
    samples = []
    for c in chosen:
        r, k = divmod(int(c), cols)
        samples.append({"row": r, "col": k, **{ch: float(maps[ch][r, k]) for ch in CHANNELS}})
    return {
        "cell_m": cell,
        "rows": rows,
        "cols": cols,
        "filled_cells": int((~empty).sum()),
        "stats": {ch: {"sum": float(maps[ch].astype(np.float64).sum()), "min": float(maps[ch].min()),
                       "max": float(maps[ch].max())} for ch in CHANNELS},
        "samples": samples,
    }


def main():
    kitti = sys.argv[1] if len(sys.argv) > 1 else "tests/data/kitti"
    out = sys.argv[2] if len(sys.argv) > 2 else "tests/data/bev/um_000000_bev.json"
    points = np.fromfile(os.path.join(kitti, "training/velodyne/um_000000.bin"), dtype=np.float32).reshape(-1, 4)
    calib = read_calib(os.path.join(kitti, "training/calib/um_000000.txt"))
    result = {"frame": "um_000000", "points": int(len(points)), "grids": []}
    for cell in (0.05, 0.25):
        result["grids"].append(describe(*bev_grid(points, calib, cell), cell))
    with open(out + ".tmp", "w") as f:
        json.dump(result, f, indent=1)
        f.write("\n")
    os.replace(out + ".tmp", out)
    for g in result["grids"]:
        print(f"cell {g['cell_m']} m: {g['rows']}x{g['cols']}, {g['filled_cells']} non-empty cells")


if __name__ == "__main__":
    main()
