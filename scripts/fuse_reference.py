#!/usr/bin/env python3
"""The reference code's CLIP fusion loop, for n2p's benchmark (nodes/kinds/benches/clip.rs runs it on the
same scene, model and visibility): per view, the points in fixed-size chunks, every slot of a
chunk encoded, visible or not (out-of-image patches are zero-padded), then masked, averaged and
normalised. PIL for cropping and bicubic resizing, onnxruntime for the image tower.

    python3 scripts/fuse_reference.py JOB.json     # prints {"seconds": ..., "patches": ...}

JOB.json: {"model": image.onnx, "threads": n, "chunk": n, "patch": P,
           "views": [{"image": png, "pixels": [[x, y], ...], "visible": [0/1, ...]}, ...]}
"""
import json
import sys
import time

import numpy as np
import onnxruntime as ort
from PIL import Image

MEAN = np.array([0.48145466, 0.4578275, 0.40821073], np.float32).reshape(3, 1, 1)
STD = np.array([0.26862954, 0.26130258, 0.27577711], np.float32).reshape(3, 1, 1)


def preprocess(patch):
    # OpenCLIP: shortest side to 224 (bicubic), centre crop 224 (a no-op for square patches), normalise.
    p = patch.resize((224, 224), Image.BICUBIC)
    a = np.asarray(p, np.float32).transpose(2, 0, 1) / 255.0
    return (a - MEAN) / STD


def main():
    job = json.load(open(sys.argv[1]))
    opts = ort.SessionOptions()
    opts.intra_op_num_threads = job["threads"]
    sess = ort.InferenceSession(job["model"], opts, providers=["CPUExecutionProvider"])
    name = sess.get_inputs()[0].name
    half, P, chunk = job["patch"] // 2, job["patch"], job["chunk"]
    n = len(job["views"][0]["visible"])
    sums, counts, patches = None, np.zeros(n), 0
    t = time.perf_counter()
    for v in job["views"]:
        img = Image.open(v["image"]).convert("RGB")
        px = np.asarray(v["pixels"], np.int64)
        vis = np.asarray(v["visible"], bool)
        for s in range(0, n, chunk):
            batch = []
            for (x, y) in px[s:s + chunk]:
                # PIL pads a crop outside the image with zeros, as the reference's slots are.
                batch.append(preprocess(img.crop((int(x) - half, int(y) - half, int(x) - half + P, int(y) - half + P))))
            emb = sess.run(None, {name: np.stack(batch).astype(np.float32)})[0]
            patches += len(batch)
            m = vis[s:s + chunk]
            if sums is None:
                sums = np.zeros((n, emb.shape[1]), np.float32)
            sums[s:s + chunk][m] += emb[m]
            counts[s:s + chunk] += m
    seen = counts > 0
    feats = sums[seen] / counts[seen, None]
    feats /= np.linalg.norm(feats, axis=1, keepdims=True)
    print(json.dumps({"seconds": time.perf_counter() - t, "patches": patches, "seen": int(seen.sum())}))


if __name__ == "__main__":
    main()
