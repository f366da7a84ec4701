#!/usr/bin/python3
"""Converts an RCM checkpoint of the authors (PyTorch Lightning) to safetensors.

    /usr/bin/python3 scripts/convert_checkpoint.py rcm_outdoor.ckpt models/rcm.safetensors
    /usr/bin/python3 scripts/convert_checkpoint.py --dtype f16 lite.ckpt models/rcm_lite.safetensors

The input is a `torch.save` file: a Lightning checkpoint (a dict whose
"state_dict" holds the model's tensors under the "matcher." prefix; optimizer
states, schedulers, hyper-parameters and callbacks are ignored) or a bare
state_dict, with or without the "matcher." prefix. The output holds every
tensor under its name without the prefix, floating tensors as F32 (or F16 with
--dtype f16), integer tensors (BatchNorm's num_batches_tracked) unchanged, and
__metadata__ {"variant": "rcm" | "lite", "source": <input file name>}.

Needs only torch and numpy (Debian's python3-torch); the safetensors format is
written here directly. Exit status: 0 on success, 1 on a bad input or output.
"""

import argparse
import json
import os
import pickle
import struct
import sys
import types

PREFIX = "matcher."
LITE_MARKER = "extractor.conv5a.weight"  # only RCM-Lite's extractor has it


class ConversionError(Exception):
    pass


class _Stub(dict):
    """Stands in for a pickled class whose module is not installed here
    (e.g. Lightning's AttributeDict or a yacs CfgNode in hyper_parameters)."""

    def __init__(self, *args, **kwargs):
        dict.__init__(self)

    def __setstate__(self, state):
        pass

    def __call__(self, *args, **kwargs):
        return _Stub()


class _TolerantUnpickler(pickle.Unpickler):
    def find_class(self, module, name):
        try:
            return super().find_class(module, name)
        except (ImportError, AttributeError):
            return _Stub


def _tolerant_pickle_module():
    """A copy of the pickle module whose Unpickler survives missing classes."""
    module = types.ModuleType("pickle")
    module.__dict__.update(pickle.__dict__)
    module.Unpickler = _TolerantUnpickler
    return module


def load_checkpoint(path):
    import torch

    if not os.path.exists(path):
        raise ConversionError(f"input '{path}' does not exist")
    if os.path.isdir(path):
        raise ConversionError(f"input '{path}' is a directory, not a checkpoint file")
    try:
        return torch.load(path, map_location="cpu")
    except (ModuleNotFoundError, AttributeError):
        pass  # a pickled class from a package not installed here: retry below
    except Exception as e:  # torch raises many kinds on a corrupt file
        raise ConversionError(f"input '{path}' is not a readable torch checkpoint: {e}") from e
    # Some torch builds (Debian's 1.13) ignore `pickle_module` unless weights_only,
    # so also swap the pickle module torch.serialization uses, for this call only.
    import torch.serialization as serialization

    tolerant = _tolerant_pickle_module()
    saved = serialization.pickle
    serialization.pickle = tolerant
    try:
        return torch.load(path, map_location="cpu", pickle_module=tolerant)
    except Exception as e:
        raise ConversionError(f"input '{path}' is not a readable torch checkpoint: {e}") from e
    finally:
        serialization.pickle = saved


def extract_state_dict(checkpoint, path):
    """The model's tensors, keys without the "matcher." prefix."""
    import torch

    if isinstance(checkpoint, dict) and isinstance(checkpoint.get("state_dict"), dict):
        state = checkpoint["state_dict"]
    elif isinstance(checkpoint, dict):
        state = checkpoint  # a bare state_dict
    else:
        kind = type(checkpoint).__name__
        raise ConversionError(f"input '{path}' holds a {kind}, not a checkpoint dict or state_dict")
    tensors = {k: v for k, v in state.items() if isinstance(k, str) and isinstance(v, torch.Tensor)}
    skipped = len(state) - len(tensors)
    if skipped:
        print(f"note: skipped {skipped} non-tensor entries", file=sys.stderr)
    prefixed = {k[len(PREFIX):]: v for k, v in tensors.items() if k.startswith(PREFIX)}
    if prefixed:
        dropped = len(tensors) - len(prefixed)
        if dropped:
            print(f"note: dropped {dropped} tensor(s) outside '{PREFIX}'", file=sys.stderr)
        tensors = prefixed
    if not tensors:
        raise ConversionError(f"input '{path}' has no '{PREFIX}' tensors (nor any model tensors)")
    return tensors


def _dtype_table():
    import torch

    return {
        torch.float32: "F32", torch.float16: "F16", torch.bfloat16: "BF16", torch.float64: "F64",
        torch.int64: "I64", torch.int32: "I32", torch.int16: "I16", torch.int8: "I8",
        torch.uint8: "U8", torch.bool: "BOOL",
    }


def tensor_bytes(t):
    import torch

    t = t.detach().cpu().contiguous()
    if t.dtype == torch.bfloat16:  # numpy has no bfloat16: same bits as int16
        t = t.view(torch.int16)
    return t.numpy().tobytes()


def write_safetensors(path, tensors, metadata):
    """Writes the format: u64 LE header length, JSON header padded to 8 bytes, data."""
    table = _dtype_table()
    header = {}
    blobs = []
    offset = 0
    for key in sorted(tensors):
        t = tensors[key]
        if t.dtype not in table:
            raise ConversionError(
                f"tensor '{key}' has dtype {t.dtype}, which safetensors cannot store")
        blob = tensor_bytes(t)
        header[key] = {"dtype": table[t.dtype], "shape": list(t.shape),
                       "data_offsets": [offset, offset + len(blob)]}
        offset += len(blob)
        blobs.append(blob)
    header["__metadata__"] = metadata
    text = json.dumps(header, separators=(",", ":")).encode("utf-8")
    text += b" " * ((8 - len(text) % 8) % 8)
    tmp = path + ".tmp"
    try:
        with open(tmp, "wb") as f:
            f.write(struct.pack("<Q", len(text)))
            f.write(text)
            for blob in blobs:
                f.write(blob)
        os.replace(tmp, path)
    except OSError as e:
        try:
            os.remove(tmp)
        except OSError:
            pass
        raise ConversionError(f"cannot write output '{path}': {e}") from e
    return 8 + len(text) + offset


def convert(args):
    if os.path.exists(args.output) and not args.force:
        raise ConversionError(f"output '{args.output}' exists; pass --force to overwrite it")
    out_dir = os.path.dirname(os.path.abspath(args.output))
    if not os.path.isdir(out_dir):
        raise ConversionError(f"output folder '{out_dir}' does not exist")

    if not os.path.exists(args.input):  # before the slow import of torch
        raise ConversionError(f"input '{args.input}' does not exist")
    import torch

    tensors = extract_state_dict(load_checkpoint(args.input), args.input)
    detected = "lite" if LITE_MARKER in tensors else "rcm"
    variant = detected if args.variant == "auto" else args.variant
    if variant != detected:
        print(f"warning: --variant {variant} given, but the tensors look like '{detected}'",
              file=sys.stderr)

    target = torch.float16 if args.dtype == "f16" else torch.float32
    out = {k: (v.to(target) if v.is_floating_point() else v) for k, v in tensors.items()}
    metadata = {"variant": variant, "source": os.path.basename(args.input)}
    size = write_safetensors(args.output, out, metadata)
    print(f"wrote {args.output}: {len(out)} tensors, {args.dtype}, variant {variant}, {size} bytes")


def main(argv=None):
    parser = argparse.ArgumentParser(
        description="Convert an RCM Lightning checkpoint (or state_dict) to safetensors for rcm.")
    parser.add_argument("input", help="checkpoint file written by torch.save (.ckpt / .pth)")
    parser.add_argument("output", help="safetensors file to write")
    parser.add_argument("--dtype", choices=["f32", "f16"], default="f32",
                        help="dtype of floating tensors in the output (default f32)")
    parser.add_argument("--variant", choices=["auto", "rcm", "lite"], default="auto",
                        help=f"model variant for the metadata; auto: 'lite' if {LITE_MARKER} "
                             "is present, else 'rcm' (default auto)")
    parser.add_argument("--force", action="store_true", help="overwrite an existing output")
    args = parser.parse_args(argv)
    try:
        convert(args)
    except ConversionError as e:
        print(f"error: {e}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
