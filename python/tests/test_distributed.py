"""rcm sfm's pair matching on a real Dask cluster on this machine (issue 19).

Two worker processes (LocalCluster, processes=True, or dask-scheduler and two
dask-worker processes started here) against one process, on entry-P10 with
SIFT and on a few small images with RCM-Lite and the parity weights:
the same database matches and keypoints byte for byte, also after a worker is
SIGKILLed mid-run, after a stopped run is resumed, and with a bad image.

Run by ctest (python/distributed); needs python3-distributed, colmap and
RCM_SHARED_DIR (CI sets it to ../shared).
"""
import os
import pathlib
import shutil
import signal
import socket
import sqlite3
import subprocess
import sys
import threading
import time

import pytest

import rcm

SHARED = os.environ.get("RCM_SHARED_DIR", "")
distributed = pytest.importorskip("distributed", reason="python3-distributed is not installed")
pytestmark = [
    pytest.mark.skipif(not SHARED or not pathlib.Path(SHARED).exists(),
                       reason="RCM_SHARED_DIR is not set (CI sets it to ../shared)"),
    pytest.mark.skipif(shutil.which("colmap") is None, reason="colmap is not installed"),
]

SIFT = dict(method="sift", resize=640, threads=1)


def scene():
    return pathlib.Path(SHARED) / "data" / "sfm" / "entry-P10"


def database_rows(output):
    """The database's keypoints and raw matches, as stored (bytes)."""
    db = sqlite3.connect(str(pathlib.Path(output) / "database.db"))
    try:
        return {
            "images": db.execute("SELECT image_id, name, camera_id FROM images "
                                 "ORDER BY image_id").fetchall(),
            "keypoints": db.execute("SELECT image_id, rows, cols, data FROM keypoints "
                                    "ORDER BY image_id").fetchall(),
            "matches": db.execute("SELECT pair_id, rows, cols, data FROM matches "
                                  "ORDER BY pair_id").fetchall(),
        }
    finally:
        db.close()


def match_files(output):
    folder = pathlib.Path(output)
    return {str(p.relative_to(folder)): p.read_bytes()
            for sub in ("matches", "keypoints") for p in sorted((folder / sub).iterdir())}


@pytest.fixture(scope="module")
def images(tmp_path_factory):
    """entry-P10's ten images and a corrupt one."""
    folder = tmp_path_factory.mktemp("entry") / "images"
    shutil.copytree(scene() / "images", folder)
    (folder / "zz_corrupt.png").write_bytes(b"not a png")
    return folder


@pytest.fixture(scope="module")
def single(images, tmp_path_factory):
    """The one-process run that the cluster runs must equal."""
    out = tmp_path_factory.mktemp("single") / "out"
    r = rcm.sfm(images, out, **SIFT)
    assert r["registered"] == 10 and r["pairs"] == 45
    return out, r


@pytest.fixture(scope="module")
def cluster():
    from dask.distributed import Client, LocalCluster
    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                      dashboard_address=None) as c, Client(c) as client:
        yield client


def test_two_workers_give_the_single_process_database(images, single, cluster, tmp_path):
    out, r1 = single
    r2 = rcm.sfm(images, tmp_path / "out", client=cluster, block_images=4, **SIFT)
    assert r2["workers"] == 2 and r2["shards"] == 6  # blocks of 4, 4 and 2 images
    assert r2["pairs_matched"] == 45 and r2["skipped"] == r1["skipped"]
    assert len(r2["skipped"]) == 1 and "zz_corrupt.png" in r2["skipped"][0]
    assert match_files(tmp_path / "out") == match_files(out)
    assert database_rows(tmp_path / "out") == database_rows(out)
    # Each image at least once; at most once per shard that touches it (a
    # worker's cache keeps images between its shards).
    assert 10 <= r2["extractions"] <= r2["image_visits"] == 4 + 8 + 6 + 4 + 6 + 2
    assert r2["verified_matches"] == r1["verified_matches"]
    assert r2["registered"] == r1["registered"] == 10
    e1 = rcm.eval_sfm(str(out), str(scene() / "cameras.txt"))
    e2 = rcm.eval_sfm(str(tmp_path / "out"), str(scene() / "cameras.txt"))
    assert e2["registered"] == e1["registered"] == 10
    assert e2["position_error_median_m"] == pytest.approx(e1["position_error_median_m"], abs=0.01)


def test_a_worker_killed_mid_run_loses_and_doubles_nothing(images, single, cluster, tmp_path):
    out, _ = single
    pids = list(cluster.run(os.getpid).values())
    killed = []

    def kill_when_started():
        matches = tmp_path / "out" / "matches"
        deadline = time.monotonic() + 120
        while time.monotonic() < deadline:
            if matches.exists() and any(matches.iterdir()):
                os.kill(pids[0], signal.SIGKILL)  # the nanny starts a new worker process
                killed.append(pids[0])
                return
            time.sleep(0.02)

    killer = threading.Thread(target=kill_when_started)
    killer.start()
    r = rcm.sfm(images, tmp_path / "out", client=cluster, block_images=1, **SIFT)
    killer.join()
    assert killed, "no result arrived to kill a worker after"
    assert r["shards"] == 45 and r["pairs_matched"] == 45
    assert match_files(tmp_path / "out") == match_files(out)
    assert database_rows(tmp_path / "out") == database_rows(out)
    assert r["registered"] == 10
    cluster.wait_for_workers(2, timeout=60)


def test_a_stopped_run_resumes_with_only_the_pairs_left(images, single, cluster, tmp_path):
    out, _ = single
    r = rcm.sfm(images, tmp_path / "out", client=cluster, block_images=4, **SIFT)
    # A driver stopped midway: some results never arrived.
    gone = sorted((tmp_path / "out" / "matches").iterdir())[::4]
    for p in gone:
        p.unlink()
    with pytest.raises(RuntimeError, match="pass --overwrite"):
        rcm.sfm(images, tmp_path / "out", client=cluster, **SIFT)
    again = rcm.sfm(images, tmp_path / "out", client=cluster, resume=True, **SIFT)
    assert again["pairs_matched"] == len(gone) and again["pairs_resumed"] == 45 - len(gone)
    assert database_rows(tmp_path / "out") == database_rows(out)
    assert r["registered"] == again["registered"] == 10


def test_an_image_that_fails_on_the_workers_is_reported_and_the_rest_kept(
        images, single, cluster, tmp_path, monkeypatch):
    out, _ = single
    folder = tmp_path / "images"
    shutil.copytree(images, folder)
    victim = folder / "entry-P10_0003.png"
    good = victim.read_bytes()
    plan_sfm = rcm._rcm.plan_sfm

    def plan_then_break(*args, **kwargs):  # readable when planned, not when matched
        plan = plan_sfm(*args, **kwargs)
        victim.write_bytes(b"truncated")
        return plan

    monkeypatch.setattr(rcm._rcm, "plan_sfm", plan_then_break)
    with pytest.raises(RuntimeError) as e:
        rcm.sfm(folder, tmp_path / "out", client=cluster, block_images=4, **SIFT)
    message = str(e.value)
    assert "9 of 45 pairs failed to match" in message
    assert "first: entry-P10_0000.png entry-P10_0003.png: " in message
    assert "fix the input and pass --resume" in message
    failed = (tmp_path / "out" / "failed.txt").read_text().splitlines()
    assert len(failed) == 9 and all("entry-P10_0003.png" in f for f in failed)
    assert len(list((tmp_path / "out" / "matches").iterdir())) == 36
    monkeypatch.undo()
    victim.write_bytes(good)
    r = rcm.sfm(folder, tmp_path / "out", client=cluster, resume=True, **SIFT)
    assert r["pairs_matched"] == 9
    assert database_rows(tmp_path / "out") == database_rows(out)
    assert not (tmp_path / "out" / "failed.txt").exists()


def test_rcm_lite_on_shipped_images_equals_one_process(cluster, tmp_path):
    """RCM-Lite with the parity weights, the images' bytes sent with the tasks."""
    import numpy as np
    folder = tmp_path / "images"
    folder.mkdir()
    for name in sorted(os.listdir(scene() / "images"))[:4]:
        shutil.copy(scene() / "images" / name, folder / name)
    weights = str(pathlib.Path(SHARED) / "parity" / "rcm_lite_random_weights.safetensors")
    options = dict(method="rcm-lite", weights=weights, resize=320, max_keypoints=256, threads=1)
    outputs = {}
    for name, kwargs in (("single", {}), ("dask", dict(client=cluster, ship_images=True,
                                                       block_images=1))):
        out = tmp_path / name
        try:
            rcm.sfm(folder, out, **options, **kwargs)
        except RuntimeError as e:  # random weights: the mapper may find no model
            assert "mapper" in str(e), e
        outputs[name] = out
    assert len(match_files(outputs["single"])) == 6 + 4
    assert match_files(outputs["dask"]) == match_files(outputs["single"])
    assert database_rows(outputs["dask"]) == database_rows(outputs["single"])
    assert np.frombuffer(database_rows(outputs["dask"])["matches"][0][3], np.uint32).size > 0


def free_port():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_command_line_on_a_scheduler_and_two_workers_started_here(images, single, tmp_path):
    out, _ = single
    port = free_port()
    address = "tcp://127.0.0.1:%d" % port
    env = dict(os.environ)
    procs = [subprocess.Popen(["dask-scheduler", "--host", "127.0.0.1", "--port", str(port),
                               "--no-dashboard", "--no-show"], env=env,
                              stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)]
    try:
        for _ in range(2):
            procs.append(subprocess.Popen(["dask-worker", address, "--nthreads", "1",
                                           "--nworkers", "1", "--no-dashboard"], env=env,
                                          stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL))
        from dask.distributed import Client
        with Client(address, timeout=60) as c:
            c.wait_for_workers(2, timeout=60)
        run = subprocess.run([sys.executable, "-m", "rcm", "sfm", str(images), "--output",
                              str(tmp_path / "out"), "--scheduler", address, "--method", "sift",
                              "--resize", "640", "--threads", "1", "--block-images", "4"],
                             capture_output=True, text=True, env=env, timeout=600)
        assert run.returncode == 0, run.stderr
        assert "registered: 10 of 10 images" in run.stdout
        assert "45/45 pairs" in run.stderr and "pairs/s" in run.stderr
        assert database_rows(tmp_path / "out") == database_rows(out)
        bad = subprocess.run([sys.executable, "-m", "rcm", "sfm", str(images), "--output",
                              str(tmp_path / "out"), "--scheduler", address, "--method", "sift"],
                             capture_output=True, text=True, env=env, timeout=120)
        assert bad.returncode == 1 and "pass --overwrite" in bad.stderr
    finally:
        for p in procs[::-1]:
            p.terminate()
        for p in procs:
            try:
                p.wait(timeout=20)
            except subprocess.TimeoutExpired:
                p.kill()
