"""Tests of scripts/render_street_pairs.py (issue 47 item 2): rendered street pairs whose depth,
intrinsics and pose carry each visible pixel to the same surface point in the other view, packed
by `rcm pack --depth-pairs`, and its refusals.

Run by ctest (python/pytest) with RCM_CLI at the `rcm` executable.
"""
import json
import os
import pathlib
import struct
import subprocess
import sys

import numpy as np
import pytest

cv2 = pytest.importorskip("cv2")

SCRIPT = pathlib.Path(__file__).resolve().parents[2] / "scripts" / "render_street_pairs.py"
CLI = os.environ.get("RCM_CLI", "rcm")


def read_depth(path):
    with open(path, "rb") as f:
        n = struct.unpack("<Q", f.read(8))[0]
        header = json.loads(f.read(n))
        return np.frombuffer(f.read(), np.float32).reshape(header["depth"]["shape"])


def photo_pack(tmp_path, with_facades=True):
    """A photo pack of textured noise: 'urban100' photos (the facades) and 'others'."""
    rng = np.random.default_rng(3)
    folders = []
    for folder, count in (("urban100", 12 if with_facades else 0), ("others", 12)):
        d = tmp_path / folder
        d.mkdir()
        for i in range(count):
            img = cv2.GaussianBlur(rng.uniform(0, 255, (300, 400)).astype(np.float32), (0, 0), 2.0)
            img = cv2.normalize(img, None, 0, 255, cv2.NORM_MINMAX).astype(np.uint8)
            cv2.imwrite(str(d / f"p{i:02d}.png"), img)
        if count:
            folders.append(str(d))
    pack = tmp_path / "photos.safetensors"
    subprocess.run([CLI, "pack", *folders, "--output", str(pack), "--max-side", "400"], check=True,
                   capture_output=True)
    return pack


def render(pack, out, *extra):
    return subprocess.run([sys.executable, str(SCRIPT), str(pack), "--output", str(out), "--size", "160x120",
                           *extra], capture_output=True, text=True)


def test_depth_pose_and_intrinsics_carry_pixels_to_the_same_texture(tmp_path):
    pack = photo_pack(tmp_path)
    out = tmp_path / "street"
    r = render(pack, out, "--scenes", "3", "--views", "4", "--seed", "5")
    assert r.returncode == 0, r.stderr
    lines = [l.split() for l in (out / "pairs.txt").read_text().splitlines() if l and not l.startswith("#")]
    assert lines, r.stdout
    agree, shuffled = [], []
    for t in lines:
        assert len(t) == 38
        i0 = cv2.imread(str(out / t[0]), 0).astype(np.float64)
        i1 = cv2.imread(str(out / t[1]), 0).astype(np.float64)
        z0, z1 = read_depth(out / t[2]), read_depth(out / t[3])
        assert z0.shape == i0.shape and z1.shape == i1.shape
        K0 = np.array(t[4:13], float).reshape(3, 3)
        K1 = np.array(t[13:22], float).reshape(3, 3)
        T = np.array(t[22:38], float).reshape(4, 4)
        np.testing.assert_allclose(T[:3, :3] @ T[:3, :3].T, np.eye(3), atol=1e-9)
        ys, xs = np.nonzero(z0 > 0)
        p = np.linalg.inv(K0) @ np.stack([xs, ys, np.ones_like(xs)]) * z0[ys, xs]
        p1 = T[:3, :3] @ p + T[:3, 3:4]
        uv = (K1 @ p1)[:2] / p1[2]
        u, v = np.round(uv).astype(int)
        inside = (p1[2] > 0) & (u >= 0) & (u < i1.shape[1]) & (v >= 0) & (v < i1.shape[0])
        u, v, xs, ys, z = u[inside], v[inside], xs[inside], ys[inside], p1[2][inside]
        visible = np.abs(z1[v, u] - z) < 0.01 * z  # the same surface point, not an occluder
        assert visible.sum() > 100
        u, v, xs, ys = u[visible], v[visible], xs[visible], ys[visible]
        agree.append(np.median(np.abs(i0[ys, xs] - i1[v, u])))
        perm = np.random.default_rng(0).permutation(len(u))
        shuffled.append(np.median(np.abs(i0[ys, xs] - i1[v[perm], u[perm]])))
    # Exact geometry: the same texture up to resampling; a wrong pose would look like shuffling.
    assert np.median(agree) < 0.35 * np.median(shuffled), (agree, shuffled)
    packed = tmp_path / "street.safetensors"
    p = subprocess.run([CLI, "pack", "--depth-pairs", str(out / "pairs.txt"), "--output", str(packed)],
                       capture_output=True, text=True)
    assert p.returncode == 0, p.stderr
    assert f"{len(lines)} depth pairs" in p.stdout + p.stderr


def test_refuses_a_folder_in_use_and_a_pack_without_facades(tmp_path):
    pack = photo_pack(tmp_path)
    used = tmp_path / "used"
    used.mkdir()
    (used / "keep.txt").write_text("mine")
    r = render(pack, used, "--scenes", "1")
    assert r.returncode != 0 and "not empty" in r.stderr
    assert (used / "keep.txt").read_text() == "mine"
    other = tmp_path / "b"
    other.mkdir()
    no_facades = photo_pack(other, with_facades=False)
    r = render(no_facades, tmp_path / "x", "--scenes", "1")
    assert r.returncode != 0 and "facade photos" in r.stderr
    r = render(tmp_path / "missing.safetensors", tmp_path / "y", "--scenes", "1")
    assert r.returncode != 0 and "missing.safetensors" in r.stderr
