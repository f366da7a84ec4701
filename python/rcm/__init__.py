"""RCM feature matching (Lu & Du, ECCV 2024) in C++, no PyTorch needed.

    rcm.Matcher(...).match(image0, image1)   matches of two images (numpy or paths)
    rcm.eval_homography(...), rcm.eval_pose(...), rcm.eval_sfm(...)   `rcm eval`
    rcm.sfm(images, output, ..., client=None)   `rcm sfm`; with a
        dask.distributed.Client its pair matching runs on the cluster
    python3 -m rcm sfm IMAGES --output DIR [--scheduler tcp://HOST:8786]
    rcm.localize(map, map_images=..., queries=..., output=...)   `rcm localize`
    rcm.eval_localize(results, ground_truth, map=None)   `rcm eval localize`
    rcm.adapt(map, minutes=10)   `rcm adapt` (experimental)

The engine is the extension module rcm._rcm; this package adds the Dask
driver (rcm.distributed) and the command line (python3 -m rcm).
"""
from . import _rcm
from ._rcm import (Matcher, Matches, adapt, eval_homography, eval_localize, eval_pose, eval_sfm,
                   kernel_cache_capacity, localize, set_kernel_cache_capacity)

__version__ = getattr(_rcm, "__version__", "unknown")


def sfm(images, output, *, client=None, ship_images=False, block_images=8, progress=False,
        **options):
    """`rcm sfm`: photos to a COLMAP reconstruction in OUTPUT/sparse; returns a summary dict.

    Without a client everything runs in this process (the C++ RunSfm). With a
    dask.distributed.Client the pair matching runs as Dask tasks, one shard
    of image blocks (block_images images each) per task, and the database,
    verification and mapper run here; the database's matches are the same,
    byte for byte. ship_images sends the images' bytes with the tasks for
    workers that do not see IMAGES. Options as for the command line: method,
    weights, pairs, tracks, resize, max_keypoints, single_camera, camera,
    resume, overwrite, threads, cache_images.
    """
    if client is None:
        if ship_images:
            raise ValueError("ship_images needs a client: without one the images are read here")
        return _rcm.sfm(str(images), str(output), progress=progress, **options)
    from . import distributed
    return distributed.sfm(images, output, client=client, ship_images=ship_images,
                           block_images=block_images, progress=progress, **options)
