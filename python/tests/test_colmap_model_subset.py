"""Tests of scripts/colmap_model_subset.py: a COLMAP text model cut to some images keeps their
lines, the observations in them and the points two of them still see; it never writes over its
input."""
import pathlib
import subprocess
import sys

SCRIPT = pathlib.Path(__file__).resolve().parents[2] / "scripts" / "colmap_model_subset.py"


def write_model(d):
    d.mkdir()
    (d / "cameras.txt").write_text("# Camera list\n1 PINHOLE 100 80 90 90 50 40\n")
    (d / "images.txt").write_text(
        "# Image list with two lines of data per image:\n"
        "1 1 0 0 0 0 0 0 1 a_01.jpg\n10 10 7 20 20 8\n"
        "2 1 0 0 0 1 0 0 1 a_02.jpg\n11 11 7 21 21 8 30 30 9\n"
        "3 1 0 0 0 2 0 0 1 b_03.jpg\n12 12 7 22 22 9\n")
    (d / "points3D.txt").write_text(
        "# 3D point list\n"
        "7 0 0 5 0 0 0 0.5 1 0 2 0 3 0\n"
        "8 1 0 5 0 0 0 0.5 1 1 2 1\n"
        "9 2 0 5 0 0 0 0.5 2 2 3 1\n")


def run(*args):
    return subprocess.run([sys.executable, str(SCRIPT), *map(str, args)], capture_output=True, text=True)


def test_keeps_the_named_images_and_the_points_they_share(tmp_path):
    model = tmp_path / "model"
    write_model(model)
    out = tmp_path / "out"
    r = run(model, "--names", r"^a_", "--output", out)
    assert r.returncode == 0, r.stderr
    images = [l for l in (out / "images.txt").read_text().splitlines() if l and not l.startswith("#")]
    assert [l.split()[-1] for l in images[0::2]] == ["a_01.jpg", "a_02.jpg"]
    # Point 9 was seen by a_02 and b_03: one kept image, so dropped and unmatched in a_02.
    assert images[3].split() == ["11", "11", "7", "21", "21", "8", "30", "30", "-1"]
    points = {l.split()[0]: l.split() for l in (out / "points3D.txt").read_text().splitlines()
              if l and not l.startswith("#")}
    assert sorted(points) == ["7", "8"]
    assert points["7"][8:] == ["1", "0", "2", "0"]  # b_03's observation removed
    assert (out / "cameras.txt").read_text() == (model / "cameras.txt").read_text()


def test_refusals(tmp_path):
    model = tmp_path / "model"
    write_model(model)
    before = (model / "images.txt").read_text()
    r = run(model, "--names", "a_", "--output", model)
    assert r.returncode != 0 and "input model" in r.stderr
    assert (model / "images.txt").read_text() == before
    r = run(model, "--names", "zzz", "--output", tmp_path / "o")
    assert r.returncode != 0 and "no image name matches" in r.stderr
    r = run(tmp_path / "nothing", "--names", "a", "--output", tmp_path / "p")
    assert r.returncode != 0 and "missing" in r.stderr
