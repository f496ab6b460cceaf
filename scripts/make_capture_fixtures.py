#!/usr/bin/env python3
"""Writes the small capture fixtures of `n2p scene import` (committed under
nodes/scene/tests/fixtures/capture/), each from its format's documentation, independently of
n2p's readers:

- colmap-text/ and colmap-bin/: one model (a PINHOLE and a SIMPLE_RADIAL camera, two images, one
  of them in a subfolder with an empty POINTS2D line), as COLMAP's read_write_model.py lays out
  cameras.txt / images.txt and cameras.bin / images.bin; plus a COLMAP 3.12 rigs.txt to be ignored.
- record3d/: the EXR + JPG export (metadata.json with w, h, dw, dh, column-major K, poses as
  [qx, qy, qz, qw, tx, ty, tz], perFrameIntrinsicCoeffs; rgb/<i>.jpg; depth/<i>.exr in metres).
- polycam/: the raw data export (keyframes/images, keyframes/cameras/<t>.json with t_00..t_23,
  16-bit millimetre depth and 8-bit confidence at a quarter of the image size).

Needs numpy, pillow and OpenEXR (`pip install numpy pillow OpenEXR`):

    python3 scripts/make_capture_fixtures.py nodes/scene/tests/fixtures/capture
"""
import json
import math
import os
import struct
import sys

import numpy as np
import OpenEXR
from PIL import Image

W, H = 8, 6  # colour images
DW, DH = 4, 3  # LiDAR depth, the same 4:3


def picture(path, seed, fmt):
    rng = np.random.default_rng(seed)
    os.makedirs(os.path.dirname(path), exist_ok=True)
    Image.fromarray(rng.integers(0, 255, (H, W, 3), dtype=np.uint8)).save(path, fmt, quality=95)


def colmap(root):
    s = math.sqrt(0.5)
    # id, model name, model id, params
    cameras = [(1, "PINHOLE", 1, [10.0, 11.0, 4.0, 3.0]), (2, "SIMPLE_RADIAL", 2, [9.0, 4.5, 3.5, 0.01])]
    # id, qvec (w, x, y, z), tvec, camera id, name, points2D (x, y, point3D id)
    images = [
        (1, [1.0, 0.0, 0.0, 0.0], [0.0, 0.0, 2.0], 1, "a.png", [(1.0, 2.0, -1), (3.0, 4.0, 7)]),
        (2, [s, 0.0, s, 0.0], [0.5, -0.25, 3.0], 2, "sub/b.png", []),
    ]
    for kind in ("text", "bin"):
        d = os.path.join(root, f"colmap-{kind}")
        model = os.path.join(d, "sparse", "0")
        os.makedirs(model, exist_ok=True)
        for i, (_, _, _, _, name, _) in enumerate(images):
            picture(os.path.join(d, "images", name), i, "PNG")
        if kind == "text":
            with open(os.path.join(model, "cameras.txt"), "w") as f:
                f.write("# Camera list with one line of data per camera:\n#   CAMERA_ID, MODEL, WIDTH, HEIGHT, PARAMS[]\n")
                f.write("# Number of cameras: 2\n")
                for cid, name, _, params in cameras:
                    f.write(f"{cid} {name} {W} {H} " + " ".join(repr(p) for p in params) + "\n")
            with open(os.path.join(model, "images.txt"), "w") as f:
                f.write("# Image list with two lines of data per image:\n")
                f.write("#   IMAGE_ID, QW, QX, QY, QZ, TX, TY, TZ, CAMERA_ID, NAME\n#   POINTS2D[] as (X, Y, POINT3D_ID)\n")
                for iid, q, t, cid, name, pts in images:
                    f.write(f"{iid} " + " ".join(repr(v) for v in q + t) + f" {cid} {name}\n")
                    f.write(" ".join(f"{x!r} {y!r} {p}" for x, y, p in pts) + "\n")
            with open(os.path.join(model, "points3D.txt"), "w") as f:
                f.write("# 3D point list with one line of data per point:\n")
            with open(os.path.join(model, "rigs.txt"), "w") as f:
                f.write("# Rig calib list with one line of data per calib:\n#   RIG_ID, NUM_SENSORS, REF_SENSOR_TYPE, REF_SENSOR_ID\n1 1 CAMERA 1\n")
        else:
            with open(os.path.join(model, "cameras.bin"), "wb") as f:
                f.write(struct.pack("<Q", len(cameras)))
                for cid, _, mid, params in cameras:
                    f.write(struct.pack("<iiQQ", cid, mid, W, H))
                    f.write(struct.pack("<" + "d" * len(params), *params))
            with open(os.path.join(model, "images.bin"), "wb") as f:
                f.write(struct.pack("<Q", len(images)))
                for iid, q, t, cid, name, pts in images:
                    f.write(struct.pack("<idddddddi", iid, *q, *t, cid))
                    f.write(name.encode() + b"\x00")
                    f.write(struct.pack("<Q", len(pts)))
                    for x, y, p in pts:
                        f.write(struct.pack("<ddq", x, y, p))
            with open(os.path.join(model, "points3D.bin"), "wb") as f:
                f.write(struct.pack("<Q", 0))


def exr(path, channel, values):
    os.makedirs(os.path.dirname(path), exist_ok=True)
    header = {"compression": OpenEXR.ZIP_COMPRESSION, "type": OpenEXR.scanlineimage}
    with OpenEXR.File(header, {channel: values.astype(np.float32)}) as f:
        f.write(path)


def record3d(root):
    d = os.path.join(root, "record3d")
    s = math.sqrt(0.5)
    meta = {
        "w": W, "h": H, "dw": DW, "dh": DH, "fps": 60, "cameraType": 1,
        "K": [10.0, 0.0, 0.0, 0.0, 10.0, 0.0, 4.0, 3.0, 1.0],
        # Frame 0 at (0, 0, 2) looking down -z at the origin; frame 1 turned 90 degrees about y,
        # at (2, 0, 0), looking down -x at the origin.
        "poses": [[0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 2.0], [0.0, s, 0.0, s, 2.0, 0.0, 0.0]],
        "perFrameIntrinsicCoeffs": [[10.0, 10.0, 4.0, 3.0], [10.5, 10.5, 4.1, 2.9]],
    }
    os.makedirs(d, exist_ok=True)
    with open(os.path.join(d, "metadata.json"), "w") as f:
        json.dump(meta, f, indent=1)
    for i in range(2):
        picture(os.path.join(d, "rgb", f"{i}.jpg"), 10 + i, "JPEG")
        depth = np.full((DH, DW), 2.0)
        depth[0, 0] = 0.0  # not measured
        exr(os.path.join(d, "depth", f"{i}.exr"), "R" if i == 0 else "Z", depth)


def polycam(root):
    d = os.path.join(root, "polycam", "keyframes")
    for i, stem in enumerate(["1000", "2000"]):
        picture(os.path.join(d, "images", f"{stem}.jpg"), 20 + i, "JPEG")
        cam = {"blur_score": 100.0 + i, "cx": 4.0, "cy": 3.0, "fx": 10.0, "fy": 10.0, "width": W, "height": H,
               "t_00": 1.0, "t_01": 0.0, "t_02": 0.0, "t_03": 0.1,
               "t_10": 0.0, "t_11": 1.0, "t_12": 0.0, "t_13": 0.2,
               "t_20": 0.0, "t_21": 0.0, "t_22": 1.0, "t_23": 2.0 + i}
        os.makedirs(os.path.join(d, "cameras"), exist_ok=True)
        with open(os.path.join(d, "cameras", f"{stem}.json"), "w") as f:
            json.dump(cam, f, indent=1)
        os.makedirs(os.path.join(d, "depth"), exist_ok=True)
        os.makedirs(os.path.join(d, "confidence"), exist_ok=True)
        Image.fromarray(np.full((DH, DW), 1500, dtype=np.uint16)).save(os.path.join(d, "depth", f"{stem}.png"))
        # ARKit levels: row 0 high, row 1 medium, row 2 low.
        conf = np.array([[2] * DW, [1] * DW, [0] * DW], dtype=np.uint8)
        Image.fromarray(conf).save(os.path.join(d, "confidence", f"{stem}.png"))


def main(root):
    colmap(root)
    record3d(root)
    polycam(root)
    print(f"wrote {root}")


if __name__ == "__main__":
    main(sys.argv[1])
