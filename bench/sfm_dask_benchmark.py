#!/usr/bin/python3
"""rcm sfm's pair matching: one process against a Dask cluster of 1 and 2
worker processes (1 thread each) on this machine (issue 19, item 5).

    PYTHONPATH=build/python /usr/bin/python3 bench/sfm_dask_benchmark.py \\
        ../shared/data/sfm/entry-P10/images [--method rcm-lite] [--resize 640]

Prints, per run: pairs per second of the matching phase (the driver's wall
time from the first task to the last result), the per-image work (extractions
against images), and the overhead per task: the cluster's busy time not
spent matching ((workers x wall - the tasks' own matching seconds) / tasks),
with the time to serialise one task's result (pickle, both ways) and a
round trip of an empty task beside it. Run it on a quiet machine.
"""
import argparse
import json
import os
import pickle
import statistics
import sys
import tempfile
import time

# The one-process baseline with the threads a Dask worker gets (Dask's nanny
# sets these to 1): read when the libraries load, so set before importing rcm.
if os.environ.get("OPENBLAS_NUM_THREADS") != "1" or os.environ.get("OMP_NUM_THREADS") != "1":
    os.environ.update(OPENBLAS_NUM_THREADS="1", OMP_NUM_THREADS="1")
    os.execv(sys.executable, [sys.executable] + sys.argv)

import rcm  # noqa: E402


def main():
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("images")
    p.add_argument("--method", default="rcm-lite")
    p.add_argument("--weights")
    p.add_argument("--resize", type=int, default=640)
    p.add_argument("--pairs", default="exhaustive")
    p.add_argument("--block-images", type=int, default=4)
    p.add_argument("--workers", type=int, nargs="+", default=[1, 2])
    p.add_argument("--json", help="write the figures here")
    args = p.parse_args()
    from dask.distributed import Client, LocalCluster

    options = dict(method=args.method, weights=args.weights, resize=args.resize,
                   pairs=args.pairs, threads=1)
    # The one-process baseline as a Dask worker runs: one BLAS thread, and
    # freed memory kept for reuse (as rcm.distributed sets up its workers).
    rcm._rcm.keep_freed_memory_for_reuse()
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        r = rcm.sfm(args.images, tmp + "/single", **options)
        rows.append(dict(run="one process", workers=1, pairs=r["pairs"],
                         seconds=r["matching_seconds"], extractions=r["extractions"],
                         images=len(r["images"]), shards=1, overhead_ms=0.0))
        for n in args.workers:
            with LocalCluster(n_workers=n, threads_per_worker=1, processes=True,
                              dashboard_address=None) as cluster, Client(cluster) as client:
                # Warm: each worker imports rcm and loads LibTorch once.
                client.run(lambda: __import__("rcm") and None)
                r = rcm.sfm(args.images, tmp + "/dask%d" % n, client=client,
                            block_images=args.block_images, **options)
                wall = r["matching_seconds"]
                overhead = (n * wall - r["task_seconds"]) / max(r["shards"], 1)
                # An empty task's round trip, and one result's serialisation.
                trips = []
                for _ in range(20):
                    t = time.perf_counter()
                    client.submit(lambda: None, pure=False).result()
                    trips.append(time.perf_counter() - t)
                rows.append(dict(run="dask, %d worker%s" % (n, "" if n == 1 else "s"), workers=n,
                                 pairs=r["pairs"], seconds=wall, extractions=r["extractions"],
                                 images=len(r["images"]), shards=r["shards"],
                                 overhead_ms=1000 * overhead,
                                 empty_task_ms=1000 * statistics.median(trips)))
        # A typical result: one shard's files as the driver receives them.
        folder = tmp + "/single"
        import pathlib
        files = [(str(f.relative_to(folder)), f.read_bytes())
                 for sub in ("matches", "keypoints") for f in pathlib.Path(folder, sub).iterdir()]
        per_shard = max(len(files) // max(rows[-1]["shards"], 1), 1)
        result = {"files": files[:per_shard], "errors": [], "pairs_matched": per_shard}
        t = time.perf_counter()
        for _ in range(20):
            pickle.loads(pickle.dumps(result))
        pickle_ms = 1000 * (time.perf_counter() - t) / 20
        result_kb = len(pickle.dumps(result)) / 1024
    print("%-18s %7s %6s %9s %8s %12s %12s %14s" % ("run", "workers", "shards", "pairs/s",
                                                    "speed-up", "extractions", "overhead/task",
                                                    "empty task"))
    base = rows[0]["pairs"] / rows[0]["seconds"]
    for row in rows:
        rate = row["pairs"] / row["seconds"]
        print("%-18s %7d %6d %9.2f %7.2fx %6d for %-3d %10.0f ms %11s" % (
            row["run"], row["workers"], row["shards"], rate, rate / base, row["extractions"],
            row["images"], row["overhead_ms"],
            "%.1f ms" % row["empty_task_ms"] if "empty_task_ms" in row else "-"))
    print("a shard's result: %.0f KiB, pickled and read back in %.2f ms" % (result_kb, pickle_ms))
    if args.json:
        with open(args.json, "w") as f:
            json.dump(dict(rows=rows, result_kib=result_kb, pickle_ms=pickle_ms), f, indent=2)
    return 0


if __name__ == "__main__":
    sys.exit(main())
