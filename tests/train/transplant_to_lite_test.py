#!/usr/bin/python3
"""Test of scripts/transplant_to_lite.py on the authors' random-weight models
(../shared/parity): the Lite model it writes loads strictly in `rcm match
--method rcm-lite`, holds RCM's tensors where names and shapes agree, Lite's
elsewhere, merge_c widened with zero columns; bad inputs are refused.

    transplant_to_lite_test.py --rcm BUILD/tools/rcm --work DIR
Needs RCM_SHARED_DIR (set by .ci/run). Exit 0 passed, 1 failed, 77 skipped.
"""
import argparse
import os
import subprocess
import sys

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.join(HERE, "..", "..", "scripts"))
import transplant_to_lite as tl  # noqa: E402

SAMPLES = "/usr/share/doc/opencv-doc/examples/data"


def main():
    p = argparse.ArgumentParser()
    p.add_argument("--rcm", required=True)
    p.add_argument("--work", required=True)
    a = p.parse_args()
    shared = os.environ.get("RCM_SHARED_DIR")
    if not shared:
        print("skipped: RCM_SHARED_DIR is not set (the parity models are in ../shared/parity)")
        return 77
    rcm_file = os.path.join(shared, "parity", "rcm_random_weights.safetensors")
    lite_file = os.path.join(shared, "parity", "rcm_lite_random_weights.safetensors")
    os.makedirs(a.work, exist_ok=True)
    out = os.path.join(a.work, "transplanted.safetensors")
    failures = []

    def check(cond, what):
        print(("ok   " if cond else "FAIL ") + what)
        if not cond:
            failures.append(what)

    for stale in ("transplanted.safetensors", "transplanted_lite_decoder.safetensors"):
        if os.path.exists(os.path.join(a.work, stale)):
            os.remove(os.path.join(a.work, stale))
    check(tl.main([rcm_file, lite_file, out]) == 0, "transplant writes a model")
    check(tl.main([rcm_file, lite_file, out]) == 1, "an existing output is refused")
    check(tl.main([rcm_file, lite_file, out, "--force"]) == 0, "--force overwrites it")
    check(tl.main([rcm_file, lite_file, lite_file, "--force"]) == 1, "output over an input refused")
    rcm = tl.read_safetensors(rcm_file)[0]
    lite = tl.read_safetensors(lite_file)[0]
    got, meta = tl.read_safetensors(out)
    check(meta.get("variant") == "rcm-lite", "metadata variant rcm-lite")
    check(sorted(got) == sorted(lite), "every Lite name, no other")
    check(all(got[k].shape == lite[k].shape for k in lite), "Lite's shapes")
    same = [k for k in rcm if rcm[k].shape == lite[k].shape]
    check(len(same) == 255, f"255 tensors share name and shape ({len(same)})")
    check(all(np.array_equal(got[k], rcm[k].astype(got[k].dtype)) for k in same),
          "those are RCM's")
    check(np.array_equal(got["extractor.conv5a.weight"], lite["extractor.conv5a.weight"]),
          "Lite-only tensors are Lite's")
    check(np.array_equal(got["extractor.up2.up.1.weight"], lite["extractor.up2.up.1.weight"]),
          "Lite's up2 (another shape) is Lite's")
    m = got["extractor.merge_c.weight"]
    check(np.array_equal(m[:, :448], rcm["extractor.merge_c.weight"]) and not m[:, 448:].any(),
          "merge_c: RCM's 448 columns, then zeros")
    dec = os.path.join(a.work, "transplanted_lite_decoder.safetensors")
    check(tl.main([rcm_file, lite_file, dec, "--decoder", "lite"]) == 0, "--decoder lite")
    got_dec = tl.read_safetensors(dec)[0]
    check(np.array_equal(got_dec["extractor.conv7a.weight"], lite["extractor.conv7a.weight"])
          and np.array_equal(got_dec["assign.assign_attn.proj.weight"],
                             rcm["assign.assign_attn.proj.weight"]),
          "--decoder lite keeps Lite's decoder, RCM's attention")
    check(tl.main([lite_file, rcm_file, os.path.join(a.work, "swapped.safetensors")]) == 1,
          "swapped inputs refused")
    if os.path.exists(os.path.join(SAMPLES, "graf1.png")):
        r = subprocess.run([a.rcm, "match", os.path.join(SAMPLES, "graf1.png"),
                            os.path.join(SAMPLES, "graf3.png"), "--method", "rcm-lite",
                            "--weights", out, "--resize", "320", "--output",
                            os.path.join(a.work, "graf.txt")], capture_output=True, text=True)
        check(r.returncode == 0 and "rcm-lite:" in r.stdout + r.stderr,
              "rcm match --method rcm-lite loads it strictly: " + (r.stdout + r.stderr).strip()[-200:])
    else:
        print("skipped the rcm match check: no opencv-doc images")
    return 1 if failures else 0


if __name__ == "__main__":
    sys.exit(main())
