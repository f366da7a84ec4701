#!/usr/bin/env python3
"""Seed corpora for the fuzz targets, from real files where they exist:
    python3 fuzz/make_seeds.py OUT_DIR SHARED_DIR
Writes OUT_DIR/<target>/ seed files (small: libFuzzer grows from there)."""
import json
import os
import struct
import sys


def safetensors(tensors, metadata=None):
    header, data = {}, b""
    for name, (dtype, shape, raw) in tensors.items():
        header[name] = {"dtype": dtype, "shape": shape,
                        "data_offsets": [len(data), len(data) + len(raw)]}
        data += raw
    if metadata:
        header["__metadata__"] = metadata
    h = json.dumps(header).encode()
    h += b" " * (-len(h) % 8)
    return struct.pack("<Q", len(h)) + h + data


def write(out, target, name, data):
    os.makedirs(os.path.join(out, target), exist_ok=True)
    with open(os.path.join(out, target, name), "wb") as f:
        f.write(data if isinstance(data, bytes) else data.encode())


def main(out, shared):
    f32 = lambda n: struct.pack(f"<{n}f", *([0.5] * n))
    write(out, "safetensors", "small", safetensors({
        "a": ("F32", [2, 3], f32(6)), "b": ("I64", [1], struct.pack("<q", 7)),
        "c": ("F16", [2], b"\x00\x3c\x00\x3c"), "d": ("BOOL", [0], b"")}, {"k": "v"}))
    write(out, "safetensors", "empty", safetensors({}))
    write(out, "checkpoint", "checkpoint", safetensors({
        "model/extractor.conv1a.weight": ("F32", [2, 1, 1, 1], f32(2)),
        "trainer/step": ("I64", [1], struct.pack("<q", 250)),
        "trainer/elapsed_seconds": ("F64", [1], struct.pack("<d", 12.5))},
        {"format": "rcm-train-checkpoint-1", "step": "250"}))
    write(out, "checkpoint", "weights", safetensors({
        "extractor.conv1a.weight": ("F32", [64, 1, 3, 3], f32(576)),
        "extractor.conv1a.bias": ("F32", [64], f32(64))}, {"variant": "rcm-lite"}))
    pose = os.path.join(shared, "data/pose/strecha_entry_p10/pairs_with_gt.txt")
    if os.path.exists(pose):
        lines = open(pose).read().splitlines()
        write(out, "pose_pairs", "strecha", "\n".join(lines[:3]) + "\n")
    k = "500 0 320 0 500 240 0 0 1"
    write(out, "pose_pairs", "synthetic", f"# c\na.png b.png 0 1 {k} {k} 1 0 0 0 0 1 0 0 0 0 1 0 0 0 0 1\n")
    graf = os.path.join(shared, "data/homography/graf")
    for n in range(2, 7):
        p = os.path.join(graf, f"H_1_{n}")
        if os.path.exists(p):
            write(out, "homography_file", f"H_1_{n}", open(p).read())
    write(out, "homography_file", "identity", "1 0 0\n0 1 0\n0 0 1\n")
    write(out, "match_file", "txt", "# rcm matches\n# method: sift\n# switched: false\n"
          "# num_matches: 2\n# columns: x0 y0 x1 y1 confidence\n1 2 3 4 0.5\n5.5 6 7 8 0.25\n")
    write(out, "match_file", "json", json.dumps({
        "method": "rcm", "image0": "a.png", "image1": "b.png", "size0": [640, 480],
        "size1": [640, 480], "switched": True, "switch_probability": 0.7, "num_matches": 1,
        "matches": [[1, 2, 3, 4, 0.9]], "num_source_keypoints": 1, "source_keypoints": [[1, 2]]}))
    cams = os.path.join(shared, "data/sfm/entry-P10/cameras.txt")
    if os.path.exists(cams):
        write(out, "cameras_txt", "ground_truth", "\n".join(open(cams).read().splitlines()[:4]) + "\n")
    write(out, "cameras_txt", "colmap_images",
          "# Image list\n1 1 0 0 0 0.1 0.2 0.3 1 a.png\n10 20 1 30 40 -1\n"
          "2 0.9 0.1 0 0 0 0 0 1 b.png\n\n")
    write(out, "cameras_txt", "colmap_points", "# 3D points\n1 0 0 0 255 255 255 0.5 1 0 2 0\n")
    write(out, "cameras_txt", "colmap_cameras", "1 PINHOLE 640 480 500 500 320 240\n")
    write(out, "cameras_txt", "pairs", "a.png b.png\n# c\nb.png c.png\n")
    write(out, "query_list", "queries",
          "# hloc query list\nq0.jpg SIMPLE_RADIAL 1600 1200 1469.2 800 600 -0.0353\n"
          "q1.jpg PINHOLE 1024 683 919.8 921.8 506.9 335.8\n"
          "q2.jpg OPENCV 640 480 500 500 320 240 0.1 -0.01 0.001 0.002\n")
    write(out, "query_list", "results",
          "q0.jpg 0.617 -0.754 -0.171 -0.145 4.65 -0.287 -0.117\n")


if __name__ == "__main__":
    main(sys.argv[1], sys.argv[2] if len(sys.argv) > 2 else "../shared")
