#!/usr/bin/python3
"""Starts an RCM-Lite model from a trained RCM one (issue 31, item 5).

    /usr/bin/python3 scripts/transplant_to_lite.py models/rcm.safetensors \
        LITE.safetensors OUT.safetensors [--decoder rcm|lite] [--max-fine-std 0.65]
        [--force]

RCM and RCM-Lite share 257 parameter names; 255 have the same shape in both
(rcm-spec.md section 0): the frozen base, the switcher, the position encoder,
the five attention layers, the assignment and the whole fine stage. Only
Lite's 1/16 level (conv5, conv6, up1, lin0), its up2 (128 -> 128 instead of
256 -> 128) and merge_c (704 inputs instead of 448) differ. This writes a
Lite model that takes:
  - from RCM: every tensor with the same name and shape, and merge_c's first
    448 input columns (lin2(d1), lin1(d2), cDa come first in both), with
    `--decoder rcm` also the decoder above the 1/8 level (conv7, conv8, up3,
    lin1, lin2, cpe_f);
  - from LITE (a Lite model or `rcm train` checkpoint): the Lite-only tensors
    and, with `--decoder lite`, Lite's own decoder;
  - merge_c's last 256 columns (lin0(d4)) set to zero, so that at the start
    the dense 1/16 descriptors are RCM's pooled ones and training opens the
    1/16 path from there.
The output is F32 with __metadata__ variant rcm-lite and the fine-stage bound.
Needs only numpy. Exit status 0, or 1 with a message on a bad input.
"""

import argparse
import json
import os
import struct
import sys

import numpy as np

DTYPES = {"F32": np.float32, "F16": np.float16, "I64": np.int64, "F64": np.float64}
CHECKPOINT_PREFIX = "model/"  # rcm train checkpoints keep the model under it
RCM_MERGE_INPUTS = 448
DECODER_PREFIXES = ("extractor.conv7", "extractor.conv8", "extractor.up3.",
                    "extractor.lin1.", "extractor.lin2.", "extractor.cpe_f")


def read_safetensors(path):
    with open(path, "rb") as f:
        raw = f.read()
    if len(raw) < 8:
        raise ValueError(f"{path}: not a safetensors file (too short)")
    n = struct.unpack("<Q", raw[:8])[0]
    header = json.loads(raw[8:8 + n])
    metadata = header.pop("__metadata__", {})
    base = 8 + n
    tensors = {}
    for name, info in header.items():
        if info["dtype"] not in DTYPES:
            raise ValueError(f"{path}: {name} has dtype {info['dtype']}")
        begin, end = info["data_offsets"]
        tensors[name] = np.frombuffer(raw[base + begin:base + end],
                                      DTYPES[info["dtype"]]).reshape(info["shape"])
    return tensors, metadata


def model_tensors(tensors):
    """The model's tensors of a model file or of an rcm train checkpoint."""
    if any(k.startswith(CHECKPOINT_PREFIX) for k in tensors):
        return {k[len(CHECKPOINT_PREFIX):]: v for k, v in tensors.items()
                if k.startswith(CHECKPOINT_PREFIX)}
    return tensors


def write_safetensors(path, tensors, metadata):
    names = sorted(tensors)
    header, offset, blobs = {"__metadata__": metadata}, 0, []
    for name in names:
        t = np.array(tensors[name], order="C")  # ascontiguousarray would make 0-d 1-d
        code = {np.dtype(np.float32): "F32", np.dtype(np.int64): "I64"}[t.dtype]
        blob = t.tobytes()
        header[name] = {"dtype": code, "shape": list(t.shape),
                        "data_offsets": [offset, offset + len(blob)]}
        offset += len(blob)
        blobs.append(blob)
    encoded = json.dumps(header).encode()
    encoded += b" " * ((8 - len(encoded) % 8) % 8)
    with open(path, "wb") as f:
        f.write(struct.pack("<Q", len(encoded)))
        f.write(encoded)
        for blob in blobs:
            f.write(blob)


def transplant(rcm, lite, decoder):
    out, taken = {}, {"rcm": 0, "lite": 0, "merge_c": 0}
    for name, lt in lite.items():
        rt = rcm.get(name)
        own_decoder = decoder == "lite" and name.startswith(DECODER_PREFIXES)
        if name == "extractor.merge_c.weight":
            if rt is None or rt.shape[1] != RCM_MERGE_INPUTS or lt.shape[1] <= RCM_MERGE_INPUTS:
                raise ValueError(f"merge_c.weight: shapes {None if rt is None else rt.shape} "
                                 f"and {lt.shape} are not RCM's and Lite's")
            w = np.zeros(lt.shape, np.float32)
            w[:, :RCM_MERGE_INPUTS] = rt.astype(np.float32)
            out[name] = w
            taken["merge_c"] += 1
        elif rt is not None and rt.shape == lt.shape and not own_decoder:
            out[name] = rt.astype(lt.dtype if lt.dtype != np.float16 else np.float32)
            taken["rcm"] += 1
        else:
            out[name] = lt.astype(np.float32) if lt.dtype != np.int64 else lt
            taken["lite"] += 1
    for name in rcm:
        if name not in lite:
            raise ValueError(f"{name}: in the RCM model but not in the Lite one")
    return out, taken


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("rcm")
    p.add_argument("lite")
    p.add_argument("output")
    p.add_argument("--decoder", choices=["rcm", "lite"], default="rcm")
    p.add_argument("--max-fine-std", type=float, default=0.65)
    p.add_argument("--force", action="store_true", help="overwrite an existing output")
    a = p.parse_args(argv)
    try:
        if os.path.realpath(a.output) in (os.path.realpath(a.rcm), os.path.realpath(a.lite)):
            raise ValueError(f"{a.output}: refusing to write the output over an input")
        if os.path.exists(a.output) and not a.force:
            raise ValueError(f"{a.output} exists; pass --force to overwrite it")
        rcm = model_tensors(read_safetensors(a.rcm)[0])
        lite = model_tensors(read_safetensors(a.lite)[0])
        if "extractor.conv5a.weight" in rcm:
            raise ValueError(f"{a.rcm}: is an RCM-Lite model, not RCM")
        if "extractor.conv5a.weight" not in lite:
            raise ValueError(f"{a.lite}: is not an RCM-Lite model (no extractor.conv5a)")
        out, taken = transplant(rcm, lite, a.decoder)
    except (OSError, ValueError, KeyError) as e:
        print(f"transplant_to_lite: {e}", file=sys.stderr)
        return 1
    write_safetensors(a.output, out, {
        "variant": "rcm-lite", "match_threshold": "0.2",
        "max_fine_std": str(a.max_fine_std),
        "transplanted_from": f"{a.rcm} + {a.lite} (decoder {a.decoder})"})
    print(f"{a.output}: {taken['rcm']} tensors from RCM, {taken['lite']} from Lite, "
          f"merge_c widened 448 -> {out['extractor.merge_c.weight'].shape[1]} (new columns zero)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
