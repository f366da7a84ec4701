"""python3 -m rcm sfm IMAGES --output DIR [--scheduler tcp://HOST:8786 | --local-workers N]

`rcm sfm` with its pair matching on a Dask cluster (issue 19): --scheduler
connects to a running dask-scheduler (its workers need `import rcm` and must
see IMAGES, or get the images' bytes with --ship-images); --local-workers N
starts a cluster of N worker processes on this machine; neither runs in this
process, as the `rcm sfm` executable does. Options as `rcm sfm`'s.
"""
import argparse
import json
import sys

from . import sfm


def _parser():
    p = argparse.ArgumentParser(prog="python3 -m rcm", description=__doc__.splitlines()[0])
    sub = p.add_subparsers(dest="command", required=True)
    s = sub.add_parser("sfm", help="photos to a COLMAP reconstruction, matching on Dask")
    s.add_argument("images", help="folder of photos (searched recursively)")
    s.add_argument("--output", required=True, help="output folder")
    where = s.add_mutually_exclusive_group()
    where.add_argument("--scheduler", help="Dask scheduler address, e.g. tcp://HOST:8786")
    where.add_argument("--local-workers", type=int, metavar="N",
                       help="start N Dask worker processes on this machine")
    s.add_argument("--ship-images", action="store_true",
                   help="send the images' bytes with the tasks (workers that do not see IMAGES)")
    s.add_argument("--block-images", type=int, default=8,
                   help="images per block; a shard is the pairs of two blocks (default 8)")
    s.add_argument("--method", default="rcm",
                   help="rcm, rcm-lite, sift, orb, akaze, alike-n, alike-l (default rcm)")
    s.add_argument("--weights", help="weights file (default: the shipped model)")
    s.add_argument("--pairs", default="exhaustive",
                   help="exhaustive, sequential:K, or a pairs file (default exhaustive)")
    s.add_argument("--tracks", default="snap", help="none, quantize, snap (default snap)")
    s.add_argument("--resize", type=int, help="matcher resize of the long side")
    s.add_argument("--max-keypoints", type=int, default=2048, help="RCM: source keypoints")
    s.add_argument("--camera", help="intrinsics: f, fx,fy or fx,fy,cx,cy in pixels")
    s.add_argument("--camera-per-image", action="store_true", help="one camera per image")
    s.add_argument("--cache-images", type=int, default=16,
                   help="images whose per-image results each matcher keeps (default 16)")
    s.add_argument("--threads", type=int, default=0,
                   help="threads for COLMAP, and for each worker's matcher (default: 1 there)")
    s.add_argument("--resume", action="store_true",
                   help="continue an interrupted run in --output: match only the pairs left")
    s.add_argument("--overwrite", action="store_true", help="replace what rcm sfm wrote in --output")
    s.add_argument("--json", help="write the summary as JSON")
    s.add_argument("--quiet", action="store_true", help="no progress on stderr")
    return p


def main(argv=None):
    args = _parser().parse_args(argv)
    options = dict(method=args.method, weights=args.weights, pairs=args.pairs, tracks=args.tracks,
                   resize=args.resize, max_keypoints=args.max_keypoints,
                   single_camera=not args.camera_per_image, camera=args.camera,
                   resume=args.resume, overwrite=args.overwrite, threads=args.threads,
                   cache_images=args.cache_images)
    client = cluster = None
    try:
        if args.scheduler or args.local_workers:
            from dask.distributed import Client, LocalCluster
            if args.local_workers:
                cluster = LocalCluster(n_workers=args.local_workers, threads_per_worker=1,
                                       processes=True, dashboard_address=":0")
                client = Client(cluster)
            else:
                client = Client(args.scheduler)
        elif args.ship_images:
            raise ValueError("--ship-images needs --scheduler or --local-workers")
        r = sfm(args.images, args.output, client=client, ship_images=args.ship_images,
                block_images=args.block_images, progress=not args.quiet, **options)
    except (RuntimeError, ValueError, OSError) as e:
        print("rcm sfm: error: %s" % e, file=sys.stderr)
        return 1
    finally:
        if client is not None:
            client.close()
        if cluster is not None:
            cluster.close()
    print("images: %d used, %d skipped" % (len(r["images"]), len(r["skipped"])))
    for s in r["skipped"]:
        print("  skipped " + s)
    print("pairs: %d (%d matched, %d from an earlier run)"
          % (r["pairs"], r["pairs_matched"], r["pairs_resumed"]))
    if r["pairs_matched"]:
        e, n = r["extractions"], len(r["images"])
        print("per-image work: %d extractions for %d images (%.0f%% of it repeated work; one "
              "process with all images cached: %d)" % (e, n, 100.0 * max(e - n, 0) / max(e, 1), n))
        if r.get("zoomed"):
            print("overlap zoom kept for %d pairs" % r["zoomed"])
    print("verified matches: %d" % r["verified_matches"])
    print("registered: %d of %d images (%d models)"
          % (r["registered"], len(r["images"]), r["models"]))
    print("model: " + r["model_dir"])
    if args.json:
        with open(args.json, "w") as f:
            json.dump(r, f, indent=2)
    return 0


if __name__ == "__main__":
    sys.exit(main())
