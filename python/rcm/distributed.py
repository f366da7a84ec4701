"""rcm sfm's pair matching on a Dask cluster (issue 19).

The driver (this process) plans the run (_rcm.plan_sfm: images, pairs, the
output folder), cuts the pairs still to match into shards of image blocks,
and submits one Dask task per shard. Each worker process keeps one matcher
(_rcm.SfmShardMatcher) and its per-image cache between tasks. A task returns
its files (each pair's match file and each image's keypoint file, the bytes a
one-process run writes); the driver writes each whole (tmp + rename) as the
task completes, then builds the database, runs COLMAP's verification and the
mapper (_rcm.finish_sfm). The database is the same, byte for byte, whatever
the order in which shards finish.

Dask places the tasks and re-runs those of a worker that dies; a result is
only written when its task has finished, and rewriting one gives the same
bytes, so nothing is lost or counted twice. A pair that fails on bad input
(an unreadable image) is reported as one process reports it, and the other
shards go on. A stopped driver started again with resume=True matches only
the pairs without a result.
"""
import os
import shutil
import sys
import tempfile
import threading
import time
import uuid

from . import _rcm

# One matcher per worker process, for the run it last served.
_WORKER = {"run": None, "matcher": None, "paths": None, "dir": None}
_WORKER_LOCK = threading.Lock()


def _worker_matcher(spec):
    if _WORKER["run"] is None and _WORKER["matcher"] is None:
        # A process that runs rcm's tasks: allocate as the rcm executables do
        # (Dask starts workers with MALLOC_TRIM_THRESHOLD_=65536, and each
        # large tensor would fault its pages in again: 2x slower here).
        _rcm.keep_freed_memory_for_reuse()
    if _WORKER["run"] != spec["run"]:
        if _WORKER["dir"]:
            shutil.rmtree(_WORKER["dir"], ignore_errors=True)
        paths, folder = spec["paths"], None
        if spec["ship_images"]:
            # Shipped images go to a folder of this worker's, one file per
            # image index (names may hold folders), extension kept for the
            # decoder.
            folder = tempfile.mkdtemp(prefix="rcm-sfm-images-")
            paths = [os.path.join(folder, "%06d%s" % (i, os.path.splitext(p)[1]))
                     for i, p in enumerate(spec["paths"])]
        _WORKER.update(run=None, matcher=None)
        _WORKER.update(run=spec["run"], paths=paths, dir=folder,
                       matcher=_rcm.SfmShardMatcher(paths, spec["names"], spec["method"],
                                                    spec["settings"], spec["threads"]))
    return _WORKER["matcher"]


def match_shard(spec, index, pairs, images=None):
    """A Dask task: matches one shard's pairs on this worker's matcher.

    images: {image index: bytes} when the driver ships them. Returns the dict
    of _rcm.SfmShardMatcher.match (files, pairs_matched, errors, ...)."""
    with _WORKER_LOCK:
        matcher = _worker_matcher(spec)
        for i, data in (images or {}).items():
            path = _WORKER["paths"][i]
            if not os.path.exists(path):
                tmp = "%s.%s.tmp" % (path, uuid.uuid4().hex)
                with open(tmp, "wb") as f:
                    f.write(data)
                os.replace(tmp, path)
        result = matcher.match(index, [tuple(p) for p in pairs])
        result["run"] = spec["run"]
        return result


def _dashboard(client):
    """Dask's dashboard address, or why there is none."""
    try:
        link = client.dashboard_link
    except Exception:  # no dashboard service: Dask raises KeyError
        link = None
    return link or "off: it needs bokeh (apt install python3-bokeh)"


def _pair_of(error, pair_index):
    """The plan's index of the pair an error ("NAME0 NAME1: why") names."""
    at = error.find(": ")
    while at >= 0:
        if error[:at] in pair_index:
            return pair_index[error[:at]]
        at = error.find(": ", at + 1)
    return len(pair_index)


class _Progress:
    """Pairs done out of all, pairs per second and an ETA, on stderr."""

    def __init__(self, total, done, enabled):
        self.total, self.done, self.enabled = total, done, enabled
        self.start, self.matched, self.last = time.monotonic(), 0, 0.0

    def step(self, matched, final=False):
        self.done += matched
        self.matched += matched
        now = time.monotonic()
        if not self.enabled or (not final and now - self.last < 1.0):
            return
        self.last = now
        rate = self.matched / max(now - self.start, 1e-9)
        left = self.total - self.done
        eta = "%.0fs" % (left / rate) if rate > 0 else "?"
        print("rcm sfm: %d/%d pairs, %.2f pairs/s, ETA %s" % (self.done, self.total, rate, eta),
              file=sys.stderr, flush=True)


def sfm(images, output, *, client, ship_images=False, block_images=8, progress=False,
        **options):
    """rcm.sfm with its pair matching on `client`'s cluster; see rcm.sfm.

    Returns rcm.sfm's dict, plus "shards", "workers", "task_seconds" (the
    matching inside the tasks, summed) and "image_visits" (images touched,
    summed over shards: the per-image work a cold cache per shard would do)."""
    from dask.distributed import as_completed

    threads = options.get("threads", 0) or 1  # per worker: one task at a time each
    plan = _rcm.plan_sfm(str(images), str(output), progress=progress, **options)
    names = plan.images
    shards = plan.shards(block_images)
    say = (lambda line: print("rcm sfm: " + line, file=sys.stderr, flush=True)) if progress \
        else (lambda line: None)
    workers = len(client.scheduler_info().get("workers", {}))
    say("%d pairs to match in %d shards of %d-image blocks on %d Dask workers (dashboard %s)"
        % (len(plan.todo), len(shards), block_images, workers, _dashboard(client)))
    spec = {"run": uuid.uuid4().hex, "names": names, "paths": plan.paths, "method": plan.method,
            "settings": plan.matcher_settings, "threads": threads, "ship_images": ship_images}
    pair_index = {"%s %s" % (names[i], names[j]): k for k, (i, j) in enumerate(plan.pairs)}
    meter = _Progress(len(plan.pairs), len(plan.pairs) - len(plan.todo), progress)
    errors, matched, extractions, zoomed, task_seconds, visits = [], 0, 0, 0, 0.0, 0
    start = time.monotonic()
    futures = {}
    try:
        if shards:
            # In a list: Dask scatters a dict as {key: value}, and the
            # same keys ("run", ...) would bring back the first run's spec.
            spec_future = client.scatter([spec], broadcast=True, hash=False)[0]
        for index, pairs in enumerate(shards):
            touched = sorted({i for p in pairs for i in p})
            visits += len(touched)
            shipped = None
            if ship_images:
                shipped = {}
                for i in touched:
                    with open(plan.paths[i], "rb") as f:
                        shipped[i] = f.read()
            future = client.submit(match_shard, spec_future, index, pairs, shipped,
                                   key="rcm-sfm-shard-%d-%s" % (index, spec["run"]), pure=False)
            futures[future] = index
        for future in as_completed(list(futures)):
            index = futures[future]
            try:
                r = future.result()
            except Exception as e:  # the task itself failed (not a bad image: those are listed)
                errors += ["%s %s: shard %d failed on the cluster: %s"
                           % (names[i], names[j], index, e) for i, j in shards[index]]
                meter.step(len(shards[index]))
                continue
            finally:
                future.release()
            if r.get("run") != spec["run"]:  # never: a result of another run's settings
                raise RuntimeError("shard %d came back from another run (%s, not %s)"
                                   % (index, r.get("run"), spec["run"]))
            _rcm.store_sfm_shard_files(plan.output, r["files"])
            matched += r["pairs_matched"]
            errors += r["errors"]
            extractions += r["extractions"]
            zoomed += r["zoomed"]
            task_seconds += r["seconds"]
            meter.step(r["pairs_matched"] + len(r["errors"]))
        meter.step(0, final=True)
    except BaseException:
        client.cancel(list(futures))
        raise
    seconds = time.monotonic() - start
    # Failures in the pairs' order, as one process lists them.
    errors.sort(key=lambda e: _pair_of(e, pair_index))
    result = _rcm.finish_sfm(plan, pairs_matched=matched, seconds=seconds,
                             extractions=extractions, errors=errors, zoomed=zoomed)
    result.update(shards=len(shards), workers=workers, task_seconds=task_seconds,
                  image_visits=visits)
    return result
