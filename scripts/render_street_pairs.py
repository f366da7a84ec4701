#!/usr/bin/env python3
"""Rendered street and courtyard pairs with exact depth, for `rcm pack --depth-pairs`.

Issue 47 item 2: real building scenes are few; rendered ones are unlimited. Each
scene is a street (two rows of box houses with a far end open to the sky) or a
courtyard (four walls), every house front textured with a facade photo from the
*train* split of a photo pack (Urban100's facades have the repeated windows; the
same photo is reused on neighbouring houses and tiled across a front, so the
rows repeat as lund's do), the ground with another train photo. Several cameras
walk the street at eye height with wide baselines, turns and zoom; every pair of
them that sees enough of the same surface becomes a training pair with its exact
depth (z in metres, 0 for the sky), intrinsics and relative pose: parallax,
occlusion and repeated fronts with exact correspondences.

  render_street_pairs.py PHOTO_PACK --output DIR [--scenes 60] [--views 4]
      [--size 512x384] [--seed 0] [--folder urban100]
  rcm pack --depth-pairs DIR/pairs.txt --output street.safetensors

Ray cast in numpy: 2x supersampled colour (area-averaged), depth at the pixel
centres; textures minified by a mip level chosen per surface and view, so
far fronts do not alias. rcm's pixel convention (the centre of the top-left
pixel is (0, 0)); poses world -> camera, T_0to1 = T1 T0^-1. Deterministic in
--seed. Depth files are safetensors with one F32 tensor `depth` (metres).
"""
import argparse
import json
import os
import struct
import sys

import cv2
import numpy as np


def read_photo_pack(path, folder_filter):
    """The train split's photos of a photo pack (rcm.photo_pack v1) as U8 arrays, by folder."""
    with open(path, "rb") as f:
        n = struct.unpack("<Q", f.read(8))[0]
        header = json.loads(f.read(n))
        base = 8 + n
        meta = header.get("__metadata__", {})
        if meta.get("format") != "rcm.photo_pack":
            sys.exit(f"render_street_pairs: {path} is not an rcm photo pack (format {meta.get('format')!r})")
        names = json.loads(meta["names"])
        splits = json.loads(meta["splits"])
        folders = json.loads(meta["folders"])
        facades, others = [], []
        for i, (name, split) in enumerate(zip(names, splits)):
            if split != "train":
                continue
            info = header[f"photo.{i}"]
            h, w = info["shape"]
            a, b = info["data_offsets"]
            f.seek(base + a)
            img = np.frombuffer(f.read(b - a), np.uint8).reshape(h, w)
            (facades if folder_filter in (folders[i] + "/" + name).lower() else others).append(img)
    return facades, others


def write_depth(path, depth):
    data = np.ascontiguousarray(depth, dtype="<f4").tobytes()
    header = {"depth": {"dtype": "F32", "shape": list(depth.shape), "data_offsets": [0, len(data)]}}
    h = json.dumps(header).encode()
    h += b" " * ((8 - len(h) % 8) % 8)
    with open(path, "wb") as f:
        f.write(struct.pack("<Q", len(h)) + h + data)


class Quad:
    """A textured rectangle: origin + a*u + b*v, (a, b) in [0, 1]^2, texture tiled tiles_u x tiles_v."""

    def __init__(self, origin, u, v, texture, tiles_u=1.0, tiles_v=1.0, shade=1.0, pyramids=None):
        self.o = np.asarray(origin, np.float64)
        self.u = np.asarray(u, np.float64)
        self.v = np.asarray(v, np.float64)
        n = np.cross(self.u, self.v)
        self.n = n / np.linalg.norm(n)
        self.tex = texture
        self.tiles = (tiles_u, tiles_v)
        self.shade = shade
        # Inverse of [u v] on the plane: a = (p - o).uu_dual, b = (p - o).vv_dual.
        g = np.array([[self.u @ self.u, self.u @ self.v], [self.u @ self.v, self.v @ self.v]])
        gi = np.linalg.inv(g)
        self.du = gi[0, 0] * self.u + gi[0, 1] * self.v
        self.dv = gi[1, 0] * self.u + gi[1, 1] * self.v
        self.pyramid = mip_pyramid(texture, {} if pyramids is None else pyramids)


def mip_pyramid(texture, pyramids):
    """The texture's mip levels, built once per texture array of a scene (the same front repeats along a row)."""
    key = id(texture)
    if key not in pyramids:
        levels = [texture.astype(np.float32)]
        while min(levels[-1].shape) > 16:
            levels.append(cv2.pyrDown(levels[-1]))
        pyramids[key] = (texture, levels)  # the texture kept too, so that its id is not reused
    return pyramids[key][1]


def facade_texture(rng, facades):
    """A facade photo, cropped to its lower 80-100 % (less sky)."""
    img = facades[rng.integers(len(facades))]
    h = img.shape[0]
    top = int(rng.uniform(0.0, 0.2) * h)
    return img[top:]


def make_scene(rng, facades, others):
    """A street or a courtyard as quads; world y points down, the ground at y = 0, the street along +z."""
    quads = []
    pyramids = {}
    kind = "street" if rng.random() < 0.7 else "courtyard"
    width = rng.uniform(8.0, 16.0)  # between the two rows of fronts
    length = rng.uniform(40.0, 80.0) if kind == "street" else rng.uniform(14.0, 30.0)
    ground = others[rng.integers(len(others))]
    quads.append(Quad([-width / 2 - 4, 0, -10], [0, 0, length + 20], [width + 8, 0, 0], ground,
                      tiles_u=(length + 20) / 6.0, tiles_v=(width + 8) / 6.0, shade=rng.uniform(0.6, 0.9)))
    sun = rng.uniform(0.55, 1.0, size=2)  # brightness of the two sides' fronts (fixed light: both views agree)
    for side, sx in ((0, -1.0), (1, 1.0)):
        z = -10.0
        texture = facade_texture(rng, facades)
        while z < length + 10:
            house_w = rng.uniform(6.0, 12.0)
            house_h = rng.uniform(6.0, 16.0)
            setback = rng.uniform(0.0, 1.5)
            if rng.random() < 0.35:  # a new neighbour; else the same front again (the repeated rows)
                texture = facade_texture(rng, facades)
            x = sx * (width / 2 + setback)
            tiles = max(1.0, round(house_w / rng.uniform(5.0, 9.0)))
            th, tw = texture.shape
            tiles_v = tiles * house_h / house_w * tw / th  # keep the photo's aspect
            if sx < 0:
                quads.append(Quad([x, -house_h, z], [0, 0, house_w], [0, house_h, 0], texture, tiles, tiles_v, sun[side], pyramids=pyramids))
            else:
                quads.append(Quad([x, -house_h, z + house_w], [0, 0, -house_w], [0, house_h, 0], texture, tiles, tiles_v, sun[side], pyramids=pyramids))
            # The side wall toward the street where the next house stands further out or in.
            side_tex = facade_texture(rng, facades)
            depth_wall = 1.5
            if sx < 0:
                quads.append(Quad([x - depth_wall, -house_h, z + house_w], [depth_wall, 0, 0], [0, house_h, 0], side_tex, 1, 1, 0.7 * sun[side], pyramids=pyramids))
            else:
                quads.append(Quad([x + depth_wall, -house_h, z], [-depth_wall, 0, 0], [0, house_h, 0], side_tex, 1, 1, 0.7 * sun[side], pyramids=pyramids))
            z += house_w
    if kind == "courtyard":
        for zw, sign in ((length, 1.0), (-2.0, -1.0)):
            texture = facade_texture(rng, facades)
            h = rng.uniform(8.0, 16.0)
            o = [-width / 2 - 2, -h, zw] if sign > 0 else [width / 2 + 2, -h, zw]
            u = [width + 4, 0, 0] if sign > 0 else [-(width + 4), 0, 0]
            tiles = max(1.0, round((width + 4) / rng.uniform(5.0, 9.0)))
            th, tw = texture.shape
            quads.append(Quad(o, u, [0, h, 0], texture, tiles, tiles * h / (width + 4) * tw / th, rng.uniform(0.6, 1.0), pyramids=pyramids))
    return quads, width, length, kind


def rotation(yaw, pitch, roll):
    """World -> camera for a camera looking along +z (yaw about y, pitch about x, roll about z)."""
    cy, sy = np.cos(yaw), np.sin(yaw)
    cp, sp = np.cos(pitch), np.sin(pitch)
    cr, sr = np.cos(roll), np.sin(roll)
    ry = np.array([[cy, 0, sy], [0, 1, 0], [-sy, 0, cy]])
    rx = np.array([[1, 0, 0], [0, cp, -sp], [0, sp, cp]])
    rz = np.array([[cr, -sr, 0], [sr, cr, 0], [0, 0, 1]])
    return (ry @ rx @ rz).T  # camera -> world is ry rx rz


def cast(quads, K, R, C, w, h):
    """Per pixel (rcm convention): the nearest quad's index (-1 sky), its (a, b) and the camera z."""
    xs, ys = np.meshgrid(np.arange(w, dtype=np.float64), np.arange(h, dtype=np.float64))
    pix = np.stack([xs.ravel(), ys.ravel(), np.ones(w * h)])
    d = R.T @ (np.linalg.inv(K) @ pix)  # world directions, camera z component 1
    best_t = np.full(w * h, np.inf)
    best_q = np.full(w * h, -1, np.int32)
    best_a = np.zeros(w * h)
    best_b = np.zeros(w * h)
    for qi, q in enumerate(quads):
        denom = q.n @ d
        with np.errstate(divide="ignore", invalid="ignore"):
            t = (q.n @ (q.o - C)) / denom
        ok = (t > 0.05) & (t < best_t)
        if not ok.any():
            continue
        idx = np.nonzero(ok)[0]
        p = C[:, None] + d[:, idx] * t[idx]
        rel = p - q.o[:, None]
        a = q.du @ rel
        b = q.dv @ rel
        inside = (a >= 0) & (a <= 1) & (b >= 0) & (b <= 1)
        idx = idx[inside]
        best_t[idx] = t[idx]
        best_q[idx] = qi
        best_a[idx] = a[inside]
        best_b[idx] = b[inside]
    z = np.where(best_q >= 0, best_t, 0.0)  # d has camera z = 1, so t is the camera z
    return best_q.reshape(h, w), best_a.reshape(h, w), best_b.reshape(h, w), z.reshape(h, w)


def shade_pixels(quads, q, a, b, sky):
    """Colour from the textures, one mip level per quad chosen by its texel footprint in this view."""
    h, w = q.shape
    out = sky.copy()
    for qi in np.unique(q):
        if qi < 0:
            continue
        quad = quads[qi]
        m = q == qi
        th, tw = quad.tex.shape
        tu = a * quad.tiles[0] * tw
        tv = b * quad.tiles[1] * th
        # Footprint: texels per pixel from horizontal/vertical neighbours inside the quad.
        gu = np.abs(np.diff(tu, axis=1))[m[:, 1:] & m[:, :-1]]
        gv = np.abs(np.diff(tv, axis=0))[m[1:, :] & m[:-1, :]]
        foot = np.median(np.concatenate([gu, gv])) if gu.size + gv.size else 1.0
        level = int(np.clip(np.floor(np.log2(max(foot, 1e-6))), 0, len(quad.pyramid) - 1))
        tex = quad.pyramid[level]
        lh, lw = tex.shape
        su = (tu[m] / tw * lw) % lw
        sv = np.clip(tv[m] / th * lh, 0, lh - 1.001) if quad.tiles[1] <= 1 else (tv[m] / th * lh) % lh
        x0 = np.floor(su).astype(np.int64)
        y0 = np.floor(sv).astype(np.int64)
        fx = su - x0
        fy = sv - y0
        x1 = (x0 + 1) % lw
        y1 = np.minimum(y0 + 1, lh - 1)
        x0 %= lw
        y0 = np.clip(y0, 0, lh - 1)
        val = (tex[y0, x0] * (1 - fx) * (1 - fy) + tex[y0, x1] * fx * (1 - fy)
               + tex[y1, x0] * (1 - fx) * fy + tex[y1, x1] * fx * fy)
        out[m] = val * quad.shade
    return out


def render(quads, K, R, C, w, h, rng_sky):
    s = 2
    K2 = np.diag([s, s, 1.0]) @ K
    K2[0, 2] = s * K[0, 2] + (s - 1) / 2.0
    K2[1, 2] = s * K[1, 2] + (s - 1) / 2.0
    q2, a2, b2, _ = cast(quads, K2, R, C, w * s, h * s)
    sky = np.tile(np.linspace(200.0, 150.0, h * s, dtype=np.float32)[:, None], (1, w * s)) * rng_sky
    colour = shade_pixels(quads, q2, a2, b2, sky)
    img = cv2.resize(colour.astype(np.float32), (w, h), interpolation=cv2.INTER_AREA)
    _, _, _, z = cast(quads, K, R, C, w, h)
    return np.clip(img + 0.5, 0, 255).astype(np.uint8), z.astype(np.float32)


def overlap(z0, K0, T0, z1, K1, T1, step=8):
    """Share of view 0's valid sample pixels that land in view 1 with agreeing depth (10 %)."""
    h, w = z0.shape
    ys, xs = np.mgrid[0:h:step, 0:w:step]
    d = z0[ys, xs]
    ok = d > 0
    if ok.sum() < 50:
        return 0.0
    pts = np.linalg.inv(K0) @ np.stack([xs[ok], ys[ok], np.ones(ok.sum())]) * d[ok]
    T = T1 @ np.linalg.inv(T0)
    p1 = T[:3, :3] @ pts + T[:3, 3:4]
    front = p1[2] > 0.1
    uv = K1 @ p1
    u = uv[0] / np.where(front, uv[2], 1)
    v = uv[1] / np.where(front, uv[2], 1)
    inside = front & (u >= 0) & (u <= w - 1) & (v >= 0) & (v <= h - 1)
    ui = np.clip(np.round(u).astype(int), 0, w - 1)
    vi = np.clip(np.round(v).astype(int), 0, h - 1)
    zt = z1[vi, ui]
    agree = inside & (zt > 0) & (np.abs(zt - p1[2]) < 0.1 * p1[2])
    return float(agree.sum()) / float(ok.sum())


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("photo_pack", help="an rcm photo pack; only its train split is used")
    ap.add_argument("--output", required=True, help="folder for images/, depth/ and pairs.txt (must not exist or be empty)")
    ap.add_argument("--scenes", type=int, default=60)
    ap.add_argument("--views", type=int, default=4, help="cameras per scene; pairs among them")
    ap.add_argument("--size", default="512x384", help="WxH of the stored views")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--folder", default="urban100", help="photos whose folder/name contains this are the facades")
    ap.add_argument("--min-overlap", type=float, default=0.15)
    ap.add_argument("--max-overlap", type=float, default=0.85)
    args = ap.parse_args()
    w, h = (int(x) for x in args.size.lower().split("x"))
    if os.path.exists(args.output) and os.listdir(args.output):
        sys.exit(f"render_street_pairs: {args.output} exists and is not empty; give another folder")
    if not os.path.isfile(args.photo_pack):
        sys.exit(f"render_street_pairs: the photo pack {args.photo_pack} does not exist")
    if w < 64 or h < 48:
        sys.exit(f"render_street_pairs: --size {args.size} is too small (at least 64x48)")
    try:
        facades, others = read_photo_pack(args.photo_pack, args.folder.lower())
    except (ValueError, KeyError, struct.error) as e:
        sys.exit(f"render_street_pairs: {args.photo_pack} is not a readable rcm photo pack ({e})")
    if not facades or not others:
        sys.exit(f"render_street_pairs: {args.photo_pack}: train split has {len(facades)} facade photos "
                 f"(folder containing {args.folder!r}) and {len(others)} others; need both")
    os.makedirs(os.path.join(args.output, "images"), exist_ok=True)
    os.makedirs(os.path.join(args.output, "depth"), exist_ok=True)
    rng = np.random.default_rng(args.seed)
    lines = []
    overlaps = []
    kinds = {"street": 0, "courtyard": 0}
    for s in range(args.scenes):
        quads, width, length, kind = make_scene(rng, facades, others)
        kinds[kind] += 1
        views = []
        z_start = rng.uniform(0.0, max(1.0, length - 25.0)) if kind == "street" else rng.uniform(2.0, length / 2)
        side = 1.0 if rng.random() < 0.5 else -1.0  # the row the walk looks at
        for v in range(args.views):
            f = w * rng.uniform(0.55, 1.4)  # about 80-40 degrees across: zoom gives scale change
            K = np.array([[f, 0, (w - 1) / 2.0], [0, f, (h - 1) / 2.0], [0, 0, 1]])
            zc = z_start + v * rng.uniform(1.5, 6.0) if kind == "street" else rng.uniform(1.0, length - 4)
            xc = rng.uniform(-width / 2 + 2.0, width / 2 - 2.0)
            C = np.array([xc, -rng.uniform(1.4, 2.2), zc])
            yaw = side * rng.uniform(0.2, 1.2) if kind == "street" else rng.uniform(-np.pi, np.pi)
            R = rotation(yaw, rng.uniform(-0.05, 0.25), rng.uniform(-0.06, 0.06))  # pitch > 0 looks up
            img, z = render(quads, K, R, C, w, h, rng.uniform(0.8, 1.1))
            T = np.eye(4)
            T[:3, :3] = R
            T[:3, 3] = -R @ C
            name = f"s{s:03d}_v{v}"
            cv2.imwrite(os.path.join(args.output, "images", name + ".png"), img)
            write_depth(os.path.join(args.output, "depth", name + ".safetensors"), z)
            views.append((name, K, T, z))
        for i in range(len(views)):
            for j in range(i + 1, len(views)):
                n0, K0, T0, z0 = views[i]
                n1, K1, T1, z1 = views[j]
                o = min(overlap(z0, K0, T0, z1, K1, T1), overlap(z1, K1, T1, z0, K0, T0))
                if not (args.min_overlap <= o <= args.max_overlap):
                    continue
                overlaps.append(o)
                T01 = T1 @ np.linalg.inv(T0)
                fields = [f"images/{n0}.png", f"images/{n1}.png", f"depth/{n0}.safetensors", f"depth/{n1}.safetensors"]
                fields += [f"{x:.10g}" for x in K0.ravel()] + [f"{x:.10g}" for x in K1.ravel()]
                fields += [f"{x:.10g}" for x in T01.ravel()]
                lines.append(" ".join(fields))
        print(f"scene {s + 1}/{args.scenes} ({kind}, {len(quads)} quads): {len(lines)} pairs so far", flush=True)
    with open(os.path.join(args.output, "pairs.txt"), "w") as f:
        f.write(f"# render_street_pairs.py {args.photo_pack} --scenes {args.scenes} --views {args.views} "
                f"--size {args.size} --seed {args.seed} --folder {args.folder}\n")
        f.write("\n".join(lines) + "\n")
    if overlaps:
        o = np.array(overlaps)
        print(f"render_street_pairs: {len(lines)} pairs from {args.scenes} scenes ({kinds['street']} streets, "
              f"{kinds['courtyard']} courtyards; {len(facades)} facade photos); overlap min {o.min():.2f} "
              f"median {np.median(o):.2f} max {o.max():.2f}; index {os.path.join(args.output, 'pairs.txt')}")
    else:
        sys.exit("render_street_pairs: no pair within the overlap range")


if __name__ == "__main__":
    main()
