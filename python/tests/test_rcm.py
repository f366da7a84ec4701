"""Tests of `import rcm` (issue 11): the same matches as `rcm match`, numpy in and
out, errors as Python exceptions, flat memory over many calls, one matcher
shared by threads, and the evaluation dicts of `rcm eval --json`.

Run by ctest (python/pytest) with PYTHONPATH at the built module and RCM_CLI at
the `rcm` executable; tests that need ../shared read RCM_SHARED_DIR.
"""
import json
import os
import pathlib
import subprocess
import threading

import numpy as np
import pytest

import rcm

SAMPLES = pathlib.Path("/usr/share/doc/opencv-doc/examples/data")
GRAF1, GRAF3 = SAMPLES / "graf1.png", SAMPLES / "graf3.png"
CLI = os.environ.get("RCM_CLI", "rcm")
SHARED = os.environ.get("RCM_SHARED_DIR", "")

needs_samples = pytest.mark.skipif(
    not (GRAF1.exists() and GRAF3.exists()),
    reason="OpenCV's sample images are missing (apt install opencv-doc)")
needs_shared = pytest.mark.skipif(
    not SHARED or not pathlib.Path(SHARED).exists(),
    reason="RCM_SHARED_DIR is not set (CI sets it to ../shared)")


def random_weights(lite=True):
    name = "rcm_lite_random_weights" if lite else "rcm_random_weights"
    return str(pathlib.Path(SHARED) / "parity" / f"{name}.safetensors")


def cli_matches(tmp_path, *args):
    """Runs `rcm match ... --output F.txt` and reads F back (N x 5)."""
    out = tmp_path / "m.txt"
    subprocess.run([CLI, "match", *map(str, args), "--output", str(out)], check=True,
                   capture_output=True)
    header = {}
    for line in out.read_text().splitlines():
        if line.startswith("# ") and ": " in line:
            key, value = line[2:].split(": ", 1)
            header[key] = value
    data = np.loadtxt(out, ndmin=2).reshape(-1, 5).astype(np.float32)
    return data, header


def gray(path):
    import cv2
    return cv2.imread(str(path), cv2.IMREAD_GRAYSCALE)


@needs_samples
@pytest.mark.parametrize("method", ["sift", "orb", "akaze"])
def test_classical_matches_equal_the_cli(tmp_path, method):
    m = rcm.Matcher(method=method, threads=1).match(str(GRAF1), str(GRAF3))
    cli, _ = cli_matches(tmp_path, GRAF1, GRAF3, "--method", method, "--threads", "1")
    assert m.points0.dtype == np.float32 and m.points0.shape == (len(cli), 2)
    np.testing.assert_array_equal(m.points0, cli[:, 0:2])
    np.testing.assert_array_equal(m.points1, cli[:, 2:4])
    np.testing.assert_array_equal(m.confidence, cli[:, 4])
    assert len(m) == len(cli) > 50


@needs_samples
@needs_shared
def test_rcm_matches_equal_the_cli(tmp_path):
    w = random_weights()
    m = rcm.Matcher(weights=w, method="rcm-lite", resize=320, threads=2).match(GRAF1, GRAF3)
    cli, header = cli_matches(tmp_path, GRAF1, GRAF3, "--method", "rcm-lite", "--weights", w,
                              "--resize", "320", "--threads", "2")
    np.testing.assert_array_equal(m.points0, cli[:, 0:2])
    np.testing.assert_array_equal(m.points1, cli[:, 2:4])
    np.testing.assert_array_equal(m.confidence, cli[:, 4])
    assert m.switched == (header["switched"] == "true")
    assert m.keypoints.ndim == 2 and m.keypoints.shape[1] == 2


@needs_samples
@needs_shared
def test_bf16_matches_equal_the_cli_bf16(tmp_path):
    w = random_weights()
    m = rcm.Matcher(weights=w, method="rcm-lite", resize=320, threads=2,
                    precision="bf16").match(GRAF1, GRAF3)
    assert rcm.Matcher(weights=w, method="rcm-lite").precision == "fp32"
    cli, _ = cli_matches(tmp_path, GRAF1, GRAF3, "--method", "rcm-lite", "--weights", w,
                         "--resize", "320", "--threads", "2", "--precision", "bf16")
    np.testing.assert_array_equal(m.points0, cli[:, 0:2])
    np.testing.assert_array_equal(m.points1, cli[:, 2:4])
    with pytest.raises(ValueError, match="fp32 or bf16"):
        rcm.Matcher(weights=w, method="rcm-lite", precision="fp16")


@needs_samples
def test_a_zoom_that_does_not_run_changes_nothing():
    # The shipped model carries zoom_gap 1.8; graf 1-3 is a viewpoint change
    # (no zoom). With a resize, the zoom resizes first (as RCM and RCM-Lite
    # would themselves, to their stride), so the matches are the same bits.
    for method in ("rcm", "rcm-lite"):
        kw = dict(method=method, resize=320, threads=2)
        off = rcm.Matcher(**kw, zoom_gap=0).match(GRAF1, GRAF3)
        never = rcm.Matcher(**kw, zoom_gap=50).match(GRAF1, GRAF3)
        assert len(off) > 20
        np.testing.assert_array_equal(off.points0, never.points0)
        np.testing.assert_array_equal(off.points1, never.points1)
        np.testing.assert_array_equal(off.keypoints, never.keypoints)
        assert off.zoom == never.zoom == 1.0
    assert rcm.Matcher().zoom_gap is None  # the weights' own setting


@needs_samples
def test_source_offset_moves_only_the_source_points():
    # source_offset=(even, odd) moves each source point by the parity of its
    # (network) pixel, x and y alike; (0, 0) gives the points as detected.
    kw = dict(threads=2, zoom_gap=0)  # no resize: caller pixels are the network's
    plain = rcm.Matcher(**kw, source_offset=(0, 0)).match(GRAF1, GRAF3)
    moved = rcm.Matcher(**kw, source_offset=(0.25, -0.375)).match(GRAF1, GRAF3)
    assert len(plain) > 20 and len(moved) == len(plain) and not plain.switched
    np.testing.assert_array_equal(plain.points0, np.round(plain.points0))  # detected: whole px
    expected = plain.points0 + np.where(plain.points0 % 2 == 0, 0.25, -0.375)
    np.testing.assert_allclose(moved.points0, expected, atol=1e-5)
    np.testing.assert_array_equal(moved.points1, plain.points1)
    assert rcm.Matcher(**kw, source_offset=(0.25, -0.375)).source_offset == [0.25, -0.375]
    assert rcm.Matcher().source_offset is None  # the weights' own


@needs_samples
def test_epipolar_band_equals_the_cli_and_defaults_to_the_weights(tmp_path):
    # The shipped weights carry epipolar_band 8 (the guided second pass);
    # epipolar_band=0 is the plain pass, as rcm match --epipolar-band 0.
    kw = dict(resize=320, threads=2)
    for band in (0, 8):
        m = rcm.Matcher(**kw, epipolar_band=band).match(GRAF1, GRAF3)
        cli, _ = cli_matches(tmp_path, GRAF1, GRAF3, "--resize", "320", "--threads", "2",
                             "--epipolar-band", str(band))
        assert len(m) > 20 and len(m) == len(cli)
        np.testing.assert_allclose(m.points0, cli[:, 0:2], atol=1e-3)
        np.testing.assert_allclose(m.points1, cli[:, 2:4], atol=1e-3)
    default = rcm.Matcher(**kw).match(GRAF1, GRAF3)
    eight = rcm.Matcher(**kw, epipolar_band=8).match(GRAF1, GRAF3)
    np.testing.assert_array_equal(default.points1, eight.points1)
    assert rcm.Matcher().epipolar_band is None  # the weights' own
    assert rcm.Matcher(epipolar_band=8).epipolar_band == 8
    with pytest.raises(ValueError, match="epipolar"):
        rcm.Matcher(epipolar_band=-1)


@needs_samples
def test_the_shipped_zoom_sharpens_a_3x_zoom_as_the_cli_does(tmp_path):
    # graf 1 against its central third enlarged 3x: the first pass's target
    # points are in the small-scale image; the shipped model's zoom (1.8)
    # matches again on the enlarged overlap. Errors in the zoomed image's pixels.
    import cv2
    g = gray(GRAF1)
    h, w = g.shape
    cw, ch = w // 3, h // 3
    x0, y0 = (w - cw) // 2, (h - ch) // 2
    zoomed = cv2.resize(g[y0:y0 + ch, x0:x0 + cw], (w, h), interpolation=cv2.INTER_LINEAR)

    def median_error(m):
        truth = np.stack([(m.points0[:, 0] - x0 + 0.5) * (w / cw) - 0.5,
                          (m.points0[:, 1] - y0 + 0.5) * (h / ch) - 0.5], axis=1)
        return np.median(np.linalg.norm(truth - m.points1, axis=1))

    m = rcm.Matcher(threads=2).match(g, zoomed)
    off = rcm.Matcher(threads=2, zoom_gap=0).match(g, zoomed)
    assert m.zoom > 1.5 and off.zoom == 1.0
    assert len(m) > 50 and median_error(m) < 0.8 * median_error(off)
    path = tmp_path / "zoomed.png"
    cv2.imwrite(str(path), zoomed)
    run = subprocess.run([CLI, "match", str(GRAF1), str(path), "--threads", "2", "--output",
                          str(tmp_path / "m.txt")], check=True, capture_output=True, text=True)
    assert f"zoomed: {m.zoom:.3g}x" in run.stdout
    cli = np.loadtxt(tmp_path / "m.txt", ndmin=2).astype(np.float32)
    np.testing.assert_array_equal(m.points1, cli[:, 2:4])


@needs_samples
def test_max_fine_std_keeps_the_surer_matches(tmp_path):
    # The shipped model (models/): the filter keeps a subset of the matches, the
    # same as the CLI's, and rejects a negative bound. 0 keeps every match, also
    # with weights that carry a bound of their own (None, the default, uses it).
    every = rcm.Matcher(resize=320, threads=2, max_fine_std=0.0).match(GRAF1, GRAF3)
    surer = rcm.Matcher(resize=320, threads=2, max_fine_std=0.75).match(GRAF1, GRAF3)
    assert rcm.Matcher().max_fine_std is None
    assert rcm.Matcher(max_fine_std=0.75).max_fine_std == 0.75
    assert 0 < surer.points0.shape[0] < every.points0.shape[0]
    rows = {tuple(r) for r in np.hstack([every.points0, every.points1])}
    assert all(tuple(r) in rows for r in np.hstack([surer.points0, surer.points1]))
    cli, _ = cli_matches(tmp_path, GRAF1, GRAF3, "--resize", "320", "--threads", "2",
                         "--max-fine-std", "0.75")
    np.testing.assert_array_equal(surer.points0, cli[:, 0:2])
    np.testing.assert_array_equal(surer.points1, cli[:, 2:4])
    with pytest.raises(ValueError, match="max_fine_std"):
        rcm.Matcher(max_fine_std=-1.0)


def homography_1_to_3():
    text = (SAMPLES / "H1to3p.xml").read_text()
    data = text.split("<data>")[1].split("</data>")[0]
    return np.array(data.split(), dtype=np.float64).reshape(3, 3)


@needs_samples
@needs_shared
def test_alike_matches_equal_the_cli_and_follow_the_homography(tmp_path):
    weights = str(pathlib.Path(SHARED) / "pretrained" / "alike-l.safetensors")
    matcher = rcm.Matcher(method="alike-l", resize=480, threads=2)  # weights from RCM_SHARED_DIR
    assert matcher.method == "alike-l" and matcher.weights == weights
    m = matcher.match(GRAF1, GRAF3)
    cli, header = cli_matches(tmp_path, GRAF1, GRAF3, "--method", "alike-l", "--weights", weights,
                              "--resize", "480", "--threads", "2")
    np.testing.assert_array_equal(m.points0, cli[:, 0:2])
    np.testing.assert_array_equal(m.points1, cli[:, 2:4])
    np.testing.assert_array_equal(m.confidence, cli[:, 4])
    assert not m.switched and len(m.keypoints) >= len(m)
    assert np.all((m.confidence >= 0) & (m.confidence <= 1))
    # Most matches follow graf's known homography.
    H = homography_1_to_3()
    p = np.c_[m.points0, np.ones(len(m))] @ H.T
    error = np.linalg.norm(p[:, :2] / p[:, 2:] - m.points1, axis=1)
    assert len(m) > 100 and np.mean(error < 3) > 0.5
    # An array in colour (BGR) gives what the path gives.
    import cv2
    by_array = matcher.match(cv2.imread(str(GRAF1)), cv2.imread(str(GRAF3)))
    np.testing.assert_array_equal(by_array.points0, m.points0)


@needs_shared
def test_eval_gives_each_alike_row_its_weights():
    graf = str(pathlib.Path(SHARED) / "data" / "homography" / "graf")
    pretrained = pathlib.Path(SHARED) / "pretrained"
    n, l = str(pretrained / "alike-n.safetensors"), str(pretrained / "alike-l.safetensors")
    # No RCM row: a plain path is the ALIKE rows' weights (here the wrong variant).
    with pytest.raises(RuntimeError, match="alike-l.safetensors.* are alike-l .*not alike-n"):
        rcm.eval_homography([graf], methods=["alike-n"], weights=[l], max_pairs=1)
    with pytest.raises(RuntimeError, match="sift takes no weights"):
        rcm.eval_homography([graf], methods=["sift"], weights=[f"sift={n}"], max_pairs=1)
    got = rcm.eval_homography([graf], methods=["alike-n", "sift"], weights=[f"alike-n={n}"],
                              max_pairs=1, threads=2)
    assert list(got) == ["alike-n", "sift"] and got["alike-n"]["pairs"] == 1
    assert got["alike-n"]["matches"] > 100


def test_alike_without_weights_says_where_they_are(monkeypatch):
    monkeypatch.delenv("RCM_SHARED_DIR", raising=False)
    with pytest.raises(FileNotFoundError, match="ALIKE weights not found; pass --weights"):
        rcm.Matcher(method="alike-l")


@needs_samples
def test_arrays_and_paths_give_the_same_matches():
    import cv2
    matcher = rcm.Matcher(method="orb", threads=1)
    by_path = matcher.match(GRAF1, str(GRAF3))
    a, b = gray(GRAF1), gray(GRAF3)
    by_array = matcher.match(a, b)
    np.testing.assert_array_equal(by_path.points0, by_array.points0)
    # BGR and float32 in [0, 1] are converted as the CLI converts files.
    bgr = matcher.match(cv2.cvtColor(a, cv2.COLOR_GRAY2BGR), (b / 255.0).astype(np.float32))
    np.testing.assert_array_equal(by_path.points1, bgr.points1)
    assert by_path.points0.flags.c_contiguous


@needs_samples
def test_scale_search_equals_the_cli(tmp_path):
    # The gated search as rcm match runs it; a gate above the plain pass's
    # count searches (the same matches as no gate), one below it keeps the pass.
    kw = dict(method="sift", threads=1, scale_search="2")
    searched = rcm.Matcher(**kw).match(GRAF1, GRAF3)
    cli, _ = cli_matches(tmp_path, GRAF1, GRAF3, "--method", "sift", "--threads", "1",
                         "--scale-search", "2")
    np.testing.assert_array_equal(searched.points0, cli[:, 0:2])
    plain = rcm.Matcher(method="sift", threads=1).match(GRAF1, GRAF3)
    gated = rcm.Matcher(**kw, scale_search_below=len(plain)).match(GRAF1, GRAF3)
    np.testing.assert_array_equal(gated.points0, plain.points0)
    ungated = rcm.Matcher(**kw, scale_search_below=len(plain) + 1).match(GRAF1, GRAF3)
    np.testing.assert_array_equal(ungated.points0, searched.points0)
    m = rcm.Matcher(**kw, scale_search_below=100)
    assert m.scale_search == [2.0] and m.scale_search_below == 100
    assert rcm.Matcher(method="sift").scale_search == []
    assert rcm.Matcher(method="sift").zoom_gap is None
    assert rcm.Matcher(method="sift", zoom_gap=2).zoom_gap == 2.0


def test_bad_arguments_raise_value_error():
    with pytest.raises(ValueError, match="--scale-search takes"):
        rcm.Matcher(method="sift", scale_search="1,4")
    with pytest.raises(ValueError, match="gates the scale search, which is off"):
        rcm.Matcher(method="sift", scale_search_below=100)
    with pytest.raises(ValueError, match="below_matches must be >= 0"):
        rcm.Matcher(method="sift", scale_search="2", scale_search_below=-1)
    with pytest.raises(ValueError, match=r"zoom_gap \(--zoom-gap\) must be 0 \(off\) or > 1"):
        rcm.Matcher(method="sift", zoom_gap=0.5)
    with pytest.raises(ValueError, match=r"source_offset \(--source-offset\) must be two numbers"):
        rcm.Matcher(method="sift", source_offset=(2, 0))
    with pytest.raises(ValueError, match="unknown matcher method"):
        rcm.Matcher(method="surf")
    with pytest.raises(ValueError, match="takes no weights"):
        rcm.Matcher(method="sift", weights="x.safetensors")
    with pytest.raises(ValueError, match="max_keypoints"):
        rcm.Matcher(method="sift", max_keypoints=0)
    with pytest.raises(ValueError, match="resize"):
        rcm.Matcher(method="sift", resize=0)
    with pytest.raises(ValueError, match="threads"):
        rcm.Matcher(method="sift", threads=0)


def test_kernel_cache_capacity_is_set_and_restored():
    before = rcm.kernel_cache_capacity()
    try:
        assert rcm.set_kernel_cache_capacity(64) == before
        assert rcm.kernel_cache_capacity() == 64
        with pytest.raises(ValueError, match="capacity must be >= 0"):
            rcm.set_kernel_cache_capacity(-1)
        assert rcm.kernel_cache_capacity() == 64
    finally:
        rcm.set_kernel_cache_capacity(before)
    assert rcm.kernel_cache_capacity() == before


def test_bad_arrays_raise_value_error():
    matcher = rcm.Matcher(method="sift")
    img = np.zeros((64, 64), np.uint8)
    cases = [
        (np.zeros((64, 64), np.int16), "uint8 or float32"),
        (np.zeros((2, 64, 64, 1), np.uint8), "dimensions"),
        (np.zeros((64,), np.uint8), "dimensions"),
        (np.zeros((64, 64, 2), np.uint8), "1 or 3 channels"),
        (np.zeros((0, 64), np.uint8), "empty"),
        (np.full((64, 64), 2.0, np.float32), r"\[0, 1\]"),
        (np.full((64, 64), np.nan, np.float32), r"\[0, 1\]"),
        ([[0, 1], [2, 3]], "numpy array or a path"),
    ]
    for bad, message in cases:
        with pytest.raises(ValueError, match=message):
            matcher.match(bad, img)
        with pytest.raises(ValueError, match=message):
            matcher.match(img, bad)


def test_missing_and_corrupt_files(tmp_path):
    matcher = rcm.Matcher(method="sift")
    with pytest.raises(FileNotFoundError, match="no_such.png does not exist"):
        matcher.match(tmp_path / "no_such.png", tmp_path / "no_such.png")
    corrupt = tmp_path / "corrupt.png"
    corrupt.write_bytes(b"not an image")
    with pytest.raises(RuntimeError, match="corrupt"):
        matcher.match(corrupt, corrupt)
    with pytest.raises(FileNotFoundError, match="weights file .*missing.safetensors"):
        rcm.Matcher(weights=str(tmp_path / "missing.safetensors"))
    bad_weights = tmp_path / "bad.safetensors"
    bad_weights.write_bytes(b"\x08\x00\x00\x00\x00\x00\x00\x00{}      ")
    with pytest.raises(RuntimeError):
        rcm.Matcher(weights=str(bad_weights))


def test_zero_keypoints_give_zero_matches():
    m = rcm.Matcher(method="sift").match(np.zeros((64, 80), np.uint8),
                                         np.zeros((64, 80), np.uint8))
    assert len(m) == 0 and m.points0.shape == (0, 2) and m.confidence.shape == (0,)


def rss_kb():
    for line in pathlib.Path("/proc/self/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1])
    raise RuntimeError("no VmRSS")


@needs_samples
def test_memory_is_flat_over_200_calls():
    import cv2
    a = cv2.resize(gray(GRAF1), (320, 256))
    b = cv2.resize(gray(GRAF3), (320, 256))
    matcher = rcm.Matcher(method="sift", threads=1)
    for _ in range(20):
        matcher.match(a, b)
    start = rss_kb()
    for _ in range(200):
        m = matcher.match(a, b)
        del m
    growth_mb = (rss_kb() - start) / 1024
    assert growth_mb < 8, f"resident memory grew by {growth_mb:.1f} MB over 200 calls"


@needs_samples
@needs_shared
def test_rcm_memory_is_flat_over_200_calls():
    import cv2
    a = cv2.resize(gray(GRAF1), (160, 128))
    b = cv2.resize(gray(GRAF3), (160, 128))
    matcher = rcm.Matcher(weights=random_weights(), method="rcm-lite", max_keypoints=256,
                          threads=2)
    for _ in range(20):
        matcher.match(a, b)
    start = rss_kb()
    for _ in range(200):
        matcher.match(a, b)
    growth_mb = (rss_kb() - start) / 1024
    assert growth_mb < 16, f"resident memory grew by {growth_mb:.1f} MB over 200 calls"


@needs_samples
def test_one_matcher_shared_by_threads_gives_the_sequential_results():
    import cv2
    images = [cv2.resize(gray(p), (320, 256)) for p in (GRAF1, GRAF3)]
    matcher = rcm.Matcher(method="akaze", threads=1)
    expected = matcher.match(images[0], images[1])
    results, errors = [], []

    def work():
        try:
            for _ in range(5):
                results.append(matcher.match(images[0], images[1]))
        except Exception as e:  # noqa: BLE001 - reported below
            errors.append(e)

    threads = [threading.Thread(target=work) for _ in range(4)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert not errors
    assert len(results) == 20
    for r in results:
        np.testing.assert_array_equal(r.points0, expected.points0)
        np.testing.assert_array_equal(r.points1, expected.points1)


@needs_samples
def test_eval_homography_returns_the_cli_json(tmp_path):
    import shutil
    seq = tmp_path / "graf"
    seq.mkdir()
    shutil.copy(GRAF1, seq / "1.png")
    shutil.copy(GRAF3, seq / "3.png")
    (seq / "H_1_3").write_text(
        (SAMPLES / "H1to3p.xml").read_text().split("<data>")[1].split("</data>")[0])
    out = tmp_path / "cli.json"
    subprocess.run([CLI, "eval", "homography", str(seq), "--method", "sift,orb", "--quiet",
                    "--json", str(out)], check=True, capture_output=True)
    got = rcm.eval_homography([str(seq)], methods=["sift", "orb"])
    cli = json.loads(out.read_text())
    for d in (got, cli):  # timing differs run to run
        for method in d.values():
            method.pop("seconds_per_pair")
    assert got == cli
    assert list(got) == ["sift", "orb"] and got["sift"]["pairs"] == 1
    # seeds=3: the pair is counted once per seed, as `rcm eval --seeds 3` counts it.
    three = rcm.eval_homography([str(seq)], methods=["orb"], seed=4, seeds=3)
    assert three["orb"]["pairs"] == 3
    with pytest.raises(ValueError, match="seeds"):
        rcm.eval_homography([str(seq)], methods=["orb"], seeds=0)


def test_eval_errors(tmp_path):
    with pytest.raises(FileNotFoundError, match="no_such_folder"):
        rcm.eval_homography([str(tmp_path / "no_such_folder")], methods=["sift"])
    with pytest.raises(ValueError, match=r"zoom_gap \(--zoom-gap\) must be 0 \(off\) or > 1"):
        rcm.Matcher(method="sift", zoom_gap=0.5)
    with pytest.raises(ValueError, match="unknown matcher method"):
        rcm.eval_homography([str(tmp_path)], methods=["surf"])
    with pytest.raises(FileNotFoundError, match="pairs file"):
        rcm.eval_pose(str(tmp_path / "pairs.txt"), str(tmp_path), methods=["sift"])
    k = "500 0 320 0 500 240 0 0 1"
    pairs = tmp_path / "pairs.txt"
    pairs.write_text(f"a.png b.png 0 0 {k} {k} 1 0 0 1 0 1 0 0 0 0 1 0 0 0 0 1\n")
    with pytest.raises(RuntimeError, match="every pair failed"):
        rcm.eval_pose(str(pairs), str(tmp_path), methods=["sift"])


@needs_shared
def test_eval_pose_on_strecha_matches_the_cli(tmp_path):
    root = pathlib.Path(SHARED) / "data" / "pose" / "strecha_entry_p10"
    out = tmp_path / "cli.json"
    subprocess.run([CLI, "eval", "pose", str(root / "pairs_with_gt.txt"), str(root / "images"),
                    "--method", "orb", "--max-pairs", "4", "--quiet", "--json", str(out)],
                   check=True, capture_output=True)
    got = rcm.eval_pose(str(root / "pairs_with_gt.txt"), str(root / "images"), methods=["orb"],
                        max_pairs=4)
    cli = json.loads(out.read_text())
    for d in (got, cli):
        for method in d.values():
            method.pop("seconds_per_pair")
    assert got == cli


@needs_samples
def test_example_script_runs(tmp_path):
    import sys
    script = pathlib.Path(__file__).resolve().parent.parent / "examples" / "match_pair.py"
    out = tmp_path / "matches.png"
    r = subprocess.run([sys.executable, str(script), str(GRAF1), str(GRAF3), "--method", "sift",
                        "--out", str(out)], capture_output=True, text=True, check=True)
    assert "homography with" in r.stdout and out.stat().st_size > 0


@needs_shared
def test_sfm_and_eval_sfm_match_the_cli(tmp_path):
    import shutil
    scene = pathlib.Path(SHARED) / "data" / "sfm" / "entry-P10"
    if shutil.which("colmap") is None:
        pytest.skip("colmap is not installed")
    r = rcm.sfm(str(scene / "images"), str(tmp_path / "out"), method="sift", resize=640,
                pairs="sequential:3", threads=2)
    assert r["registered"] >= 3 and r["pairs"] == 24
    got = rcm.eval_sfm(str(tmp_path / "out"), str(scene / "cameras.txt"))
    out = tmp_path / "cli.json"
    subprocess.run([CLI, "eval", "sfm", str(tmp_path / "out"), str(scene / "cameras.txt"),
                    "--json", str(out)], check=True, capture_output=True)
    assert got == json.loads(out.read_text())
    with pytest.raises(RuntimeError, match="pass --overwrite"):
        rcm.sfm(str(scene / "images"), str(tmp_path / "out"), method="sift")
    with pytest.raises(ValueError, match="unknown track merging"):
        rcm.sfm(str(scene / "images"), str(tmp_path / "o2"), method="sift", tracks="all")
    with pytest.raises(FileNotFoundError):
        rcm.eval_sfm(str(tmp_path / "none"), str(scene / "cameras.txt"))


@needs_shared
def test_localize_and_eval_localize_match_the_cli(tmp_path):
    import shutil
    scene = pathlib.Path(SHARED) / "data" / "sfm" / "entry-P10"
    if shutil.which("colmap") is None:
        pytest.skip("colmap is not installed")
    cams = [l.split() for l in (scene / "cameras.txt").read_text().splitlines()
            if l.strip() and not l.startswith("#")]
    views, queries = tmp_path / "views", tmp_path / "queries"
    views.mkdir()
    queries.mkdir()
    for c in cams[:4]:
        (views / c[0]).symlink_to(scene / "images" / c[0])
    (queries / cams[4][0]).symlink_to(scene / "images" / cams[4][0])
    qlist = tmp_path / "queries.txt"
    qlist.write_text(" ".join([cams[4][0], "PINHOLE"] + cams[4][1:7]) + "\n")
    subprocess.run([CLI, "sfm", str(views), "--output", str(tmp_path / "map"), "--method", "sift",
                    "--resize", "640", "--poses", str(scene / "cameras.txt")], check=True,
                   capture_output=True)
    r = rcm.localize(str(tmp_path / "map"), map_images=str(views), queries=str(qlist),
                     query_images=str(queries), output=str(tmp_path / "py.txt"), method="sift",
                     resize=640)
    assert r["localized"] == 1 and r["queries"][0]["name"] == cams[4][0]
    assert r["queries"][0]["inliers"] >= 50
    assert not r["queries"][0]["retried_full_size"]
    assert r["queries"][0]["stages"]["matching"] > 0
    # A map of given poses: the pose is refined on the map's cameras (auto).
    assert r["queries"][0]["refinement_views"] >= 2
    subprocess.run([CLI, "localize", str(tmp_path / "map"), "--map-images", str(views),
                    "--queries", str(qlist), "--query-images", str(queries), "--output",
                    str(tmp_path / "cli.txt"), "--method", "sift", "--resize", "640"],
                   check=True, capture_output=True)
    assert (tmp_path / "py.txt").read_text() == (tmp_path / "cli.txt").read_text()
    got = rcm.eval_localize(str(tmp_path / "py.txt"), str(scene / "cameras.txt"))
    assert got["localized"] == 1 and got["recall"][0]["recall"] == 1.0
    with pytest.raises(RuntimeError, match="exists: pass --resume"):
        rcm.localize(str(tmp_path / "map"), map_images=str(views), queries=str(qlist),
                     query_images=str(queries), output=str(tmp_path / "py.txt"), method="sift")
    with pytest.raises(ValueError, match="retrieval must be >= 0"):
        rcm.localize(str(tmp_path / "map"), map_images=str(views), queries=str(qlist),
                     query_images=str(queries), output=str(tmp_path / "x.txt"), retrieval=-1)
    with pytest.raises(ValueError, match="resize must be 'auto', None or a long side > 0"):
        rcm.localize(str(tmp_path / "map"), map_images=str(views), queries=str(qlist),
                     query_images=str(queries), output=str(tmp_path / "w.txt"), resize="half")
    with pytest.raises(ValueError, match="pose refinement must be auto, views or none"):
        rcm.localize(str(tmp_path / "map"), map_images=str(views), queries=str(qlist),
                     query_images=str(queries), output=str(tmp_path / "z.txt"),
                     pose_refinement="bundle")
    with pytest.raises(FileNotFoundError):
        rcm.localize(str(tmp_path / "nomap"), map_images=str(views), queries=str(qlist),
                     output=str(tmp_path / "y.txt"))



def test_adapt_leaves_a_thin_map_as_it_is_and_says_why(tmp_path):
    """rcm.adapt is `rcm adapt`: six images hold two aside, fewer than the rule
    localises, so nothing is trained and the report says so; bad arguments
    are ValueError, a missing map FileNotFoundError."""
    sparse = tmp_path / "map" / "sparse"
    sparse.mkdir(parents=True)
    photos = tmp_path / "photos"
    photos.mkdir()
    (sparse / "cameras.txt").write_text("1 PINHOLE 640 480 500 500 320 240\n")
    (sparse / "images.txt").write_text(
        "".join(f"{i} 1 0 0 0 {i} 0 0 1 v{i}.png\n1 1 -1\n" for i in range(1, 7)))
    (sparse / "points3D.txt").write_text("")
    for i in range(1, 7):
        (photos / f"v{i}.png").write_bytes(b"")  # only their names are checked before training
    r = rcm.adapt(str(tmp_path / "map"), map_images=str(photos))
    assert not r["trained"] and not r["kept"] and r["rule"] == "localize"
    assert r["held"] == ["v2.png", "v5.png"]
    assert r["decision"].startswith("not adapted: 2 held-aside images, the rule needs 5")
    assert json.loads((tmp_path / "map" / "adapt" / "report.json").read_text()) == r
    assert not (tmp_path / "map" / "adapted_rcm.safetensors").exists()
    with pytest.raises(RuntimeError, match="pass --force"):
        rcm.adapt(str(tmp_path / "map"), map_images=str(photos))
    with pytest.raises(ValueError, match="--rule must be localize or pairs"):
        rcm.adapt(str(tmp_path / "map"), map_images=str(photos), rule="votes", force=True)
    with pytest.raises(ValueError, match="--minutes must be > 0"):
        rcm.adapt(str(tmp_path / "map"), map_images=str(photos), minutes=0, force=True)
    with pytest.raises(FileNotFoundError):
        rcm.adapt(str(tmp_path / "nomap"))

@needs_samples
def test_a_shard_is_matched_in_an_order_that_reuses_the_cache():
    """SfmShardMatcher (the Dask workers' matcher) orders a shard's pairs for its
    cache, as rcm sfm's one process does: with a cache of two images, (0, 1),
    (2, 3), (1, 0) run as (0, 1), (1, 0), (2, 3): 4 extractions, not 6; the
    files are those of each pair; a pair naming no image refuses the shard
    before anything is matched."""
    from rcm import _rcm
    names = ["graf1.png", "graf3.png", "box.png", "box_in_scene.png"]
    paths = [str(SAMPLES / n) for n in names]
    settings = dict(method="sift", weights="", max_keypoints=2048, match_threshold=None,
                    keypoint_threshold=0.0005, resize_long_side=320, max_features=500,
                    ratio=0.8, device="cpu", precision="fp32", max_fine_std=None,
                    cache_images=2)
    matcher = _rcm.SfmShardMatcher(paths, names, "sift", settings, 1)
    r = matcher.match(0, [(0, 1), (2, 3), (1, 0)])
    assert r["pairs_matched"] == 3 and not r["errors"]
    assert r["extractions"] == 4
    files = {path for path, _ in r["files"]}
    assert {"matches/graf1.png__graf3.png.txt", "matches/box.png__box_in_scene.png.txt",
            "matches/graf3.png__graf1.png.txt"} <= files, files
    with pytest.raises(RuntimeError, match=r"shard 1: pair \(0, 9\) is outside the 4 images"):
        matcher.match(1, [(2, 3), (0, 9)])
    assert matcher.match(2, [(2, 3)])["extractions"] == 0  # nothing was matched: still cached


@needs_samples
def test_peak_ratio_equals_the_cli(tmp_path):
    # The assignment's ratio test, as rcm match --peak-ratio: fewer matches
    # at 0.5; the shipped weights carry none (None: the weights' own, off).
    kw = dict(resize=320, threads=2)
    m = rcm.Matcher(**kw, peak_ratio=0.5).match(GRAF1, GRAF3)
    cli, _ = cli_matches(tmp_path, GRAF1, GRAF3, "--resize", "320", "--threads", "2",
                         "--peak-ratio", "0.5")
    assert len(m) > 10 and len(m) == len(cli)
    np.testing.assert_allclose(m.points1, cli[:, 2:4], atol=1e-3)
    assert len(m) < len(rcm.Matcher(**kw).match(GRAF1, GRAF3))
    assert rcm.Matcher().peak_ratio is None
    assert rcm.Matcher(peak_ratio=0.5).peak_ratio == 0.5
    with pytest.raises(ValueError, match="peak_ratio"):
        rcm.Matcher(peak_ratio=0)


@needs_samples
def test_rotation_search_turns_a_sideways_photo_back_as_the_cli_does(tmp_path):
    # graf3 turned 90 degrees clockwise: RCM's features are not rotation
    # invariant, so the plain pass finds few inliers; the search finds the
    # turn back, 90 degrees counter-clockwise, and returns image 1's points
    # in the turned photo as given, as rcm match does.
    import cv2
    turned = tmp_path / "graf3_cw.png"
    cv2.imwrite(str(turned), cv2.rotate(gray(GRAF3), cv2.ROTATE_90_CLOCKWISE))
    kw = dict(resize=320, threads=2)
    m = rcm.Matcher(**kw, rotation_search_below=50).match(GRAF1, turned)
    assert m.quarter_turns == 1
    cli, _ = cli_matches(tmp_path, GRAF1, turned, "--resize", "320", "--threads", "2",
                         "--rotation-search-below", "50")
    assert len(m) == len(cli)
    np.testing.assert_allclose(m.points1, cli[:, 2:4], atol=1e-3)
    # Image 1's points lie where the upright pass's do, turned:
    # (x, y) upright -> (h - 1 - y, x) turned clockwise, h = graf3's height.
    upright = rcm.Matcher(**kw).match(GRAF1, GRAF3)
    h = gray(GRAF3).shape[0]
    back = np.stack([m.points1[:, 1], h - 1 - m.points1[:, 0]], axis=1)
    d = np.abs(back[:, None, :] - upright.points1[None, :, :]).max(axis=2).min(axis=1)
    assert len(m) > 0.5 * len(upright) and np.median(d) < 1.0
    # The shipped weights carry the search (rotation_search_below 50 in their
    # metadata): left out, it runs; 0 turns it off.
    assert rcm.Matcher(**kw).match(GRAF1, turned).quarter_turns == 1
    assert rcm.Matcher(**kw, rotation_search_below=0).match(GRAF1, turned).quarter_turns == 0
    assert rcm.Matcher().rotation_search_below is None
    assert rcm.Matcher(rotation_search_below=50).rotation_search_below == 50
    with pytest.raises(ValueError, match="rotation_search_below"):
        rcm.Matcher(rotation_search_below=-1)
