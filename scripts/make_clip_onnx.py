#!/usr/bin/env python3
"""Writes a random-weight CLIP with OpenCLIP's exact two-tower interface as ONNX, using only the
`onnx` package and numpy (no torch): `image.onnx` (f32[N,3,224,224] "image" -> f32[N,D] "embedding")
and `text.onnx` (i64[N,77] "text" -> f32[N,D] "embedding"), plus `model.json` describing them.

The architecture is OpenCLIP's ViT: patch convolution, class token, positional embeddings, pre-LN
transformer blocks (GELU MLP), post-LN on the class token, projection; the text tower is a causal
transformer read out at the end-of-text token (the highest id, as OpenCLIP's argmax does). The
weights are random, so the embeddings mean nothing; tests use them to exercise loading, batching
and shapes, `tiny-512` gives ViT-B's 512-d embeddings at the tiny config's cost (real-size feature
artifacts), and the full-size `vit-b-16` config has the compute of the real ViT-B/16 for speed
measurements.

    python3 scripts/make_clip_onnx.py --config tiny --out target/n2p-assets/models/clip-random-tiny
    python3 scripts/make_clip_onnx.py --config vit-b-16 --out target/n2p-assets/models/clip-random-vit-b-16
"""
import argparse
import json
import os

import numpy as np
import onnx
from onnx import TensorProto, helper

import onnx_graph

CONFIGS = {
    # name: (embed, image width, image layers, image heads, patch, text width, text layers, text heads)
    "tiny": (32, 32, 1, 2, 32, 32, 1, 2),
    # ViT-B's 512-d embeddings with a tiny tower: real-size feature artifacts, seconds of compute.
    "tiny-512": (512, 32, 1, 2, 32, 32, 1, 2),
    "vit-b-16": (512, 768, 12, 12, 16, 512, 12, 8),
    "vit-b-32": (512, 768, 12, 12, 32, 512, 12, 8),
}
IMAGE = 224
CONTEXT = 77
VOCAB = 49408
OPSET = 17


class Graph(onnx_graph.Graph):
    """Random weights, scaled so activations stay in range."""

    def __init__(self, rng):
        super().__init__()
        self.rng = rng

    def weight(self, base, shape, std):
        return self.const(base, (self.rng.standard_normal(shape) * std).astype(np.float32))

    def linear(self, x, din, dout, bias=True):
        y = self.op("MatMul", [x, self.weight("w", (din, dout), din ** -0.5)])
        if bias:
            y = self.op("Add", [y, self.const("b", np.zeros(dout, np.float32))])
        return y

    def layer_norm(self, x, width):
        return self.op(
            "LayerNormalization",
            [x, self.const("ln_g", np.ones(width, np.float32)), self.const("ln_b", np.zeros(width, np.float32))],
            axis=-1,
            epsilon=1e-5,
        )

    def attention(self, x, width, heads, mask=None):
        hd = width // heads
        split = self.const("shape", np.array([0, 0, heads, hd], np.int64))
        q, k, v = (self.heads(self.linear(x, width, width), split) for _ in range(3))
        return self.linear(self.attend(q, k, v, width, hd, mask), width, width)

    def block(self, x, width, heads, mask=None):
        x = self.op("Add", [x, self.attention(self.layer_norm(x, width), width, heads, mask)])
        h = self.gelu(self.linear(self.layer_norm(x, width), width, 4 * width))
        return self.op("Add", [x, self.linear(h, 4 * width, width)])


def image_tower(cfg, rng):
    embed, width, layers, heads, patch = cfg[:5]
    g = Graph(rng)
    grid = IMAGE // patch
    x = g.op("Conv", ["image", g.weight("conv", (width, 3, patch, patch), (3 * patch * patch) ** -0.5)], strides=[patch, patch])
    x = g.op("Transpose", [g.op("Reshape", [x, g.const("shape", np.array([0, width, grid * grid], np.int64))])], perm=[0, 2, 1])
    # The class token, broadcast to the batch: zeros shaped like one patch row, plus the embedding.
    first = g.op("Slice", [x, g.const("i", np.array([0], np.int64)), g.const("i", np.array([1], np.int64)), g.const("i", np.array([1], np.int64))])
    cls = g.op("Add", [g.op("Mul", [first, g.const("c", np.array(0.0, np.float32))]), g.weight("cls", (1, 1, width), width ** -0.5)])
    x = g.op("Concat", [cls, x], axis=1)
    x = g.op("Add", [x, g.weight("pos", (1, grid * grid + 1, width), 0.01)])
    x = g.layer_norm(x, width)
    for _ in range(layers):
        x = g.block(x, width, heads)
    cls = g.op("Squeeze", [g.op("Slice", [x, g.const("i", np.array([0], np.int64)), g.const("i", np.array([1], np.int64)), g.const("i", np.array([1], np.int64))]), g.const("i", np.array([1], np.int64))])
    out = g.linear(g.layer_norm(cls, width), width, embed, bias=False)
    g.nodes.append(helper.make_node("Identity", [out], ["embedding"]))
    return helper.make_graph(
        g.nodes, "clip_image",
        [helper.make_tensor_value_info("image", TensorProto.FLOAT, ["N", 3, IMAGE, IMAGE])],
        [helper.make_tensor_value_info("embedding", TensorProto.FLOAT, ["N", embed])],
        g.inits,
    )


def text_tower(cfg, rng):
    embed, width, layers, heads = cfg[0], cfg[5], cfg[6], cfg[7]
    g = Graph(rng)
    x = g.op("Gather", [g.weight("tok", (VOCAB, width), 0.02), "text"], axis=0)
    x = g.op("Add", [x, g.weight("pos", (CONTEXT, width), 0.01)])
    mask = g.const("mask", np.triu(np.full((CONTEXT, CONTEXT), -1e9, np.float32), 1))
    for _ in range(layers):
        x = g.block(x, width, heads, mask)
    x = g.layer_norm(x, width)
    # Read out at the end-of-text token: one-hot of argmax(ids) times the sequence.
    eot = g.op("ArgMax", ["text"], axis=-1, keepdims=0)
    onehot = g.op("OneHot", [eot, g.const("depth", np.array(CONTEXT, np.int64)), g.const("vals", np.array([0.0, 1.0], np.float32))], axis=-1)
    pooled = g.op("Squeeze", [g.op("MatMul", [g.op("Unsqueeze", [onehot, g.const("i", np.array([1], np.int64))]), x]), g.const("i", np.array([1], np.int64))])
    out = g.linear(pooled, width, embed, bias=False)
    g.nodes.append(helper.make_node("Identity", [out], ["embedding"]))
    return helper.make_graph(
        g.nodes, "clip_text",
        [helper.make_tensor_value_info("text", TensorProto.INT64, ["N", CONTEXT])],
        [helper.make_tensor_value_info("embedding", TensorProto.FLOAT, ["N", embed])],
        g.inits,
    )


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--config", choices=sorted(CONFIGS), default="tiny")
    ap.add_argument("--out", required=True)
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()
    cfg = CONFIGS[args.config]
    os.makedirs(args.out, exist_ok=True)
    for name, build in [("image", image_tower), ("text", text_tower)]:
        model = helper.make_model(build(cfg, np.random.default_rng(args.seed + (name == "text"))),
                                  opset_imports=[helper.make_opsetid("", OPSET)], producer_name="n2p make_clip_onnx")
        model.ir_version = 8
        onnx.checker.check_model(model)
        tmp = os.path.join(args.out, f".{name}.onnx.tmp")
        onnx.save(model, tmp)
        os.replace(tmp, os.path.join(args.out, f"{name}.onnx"))
    with open(os.path.join(args.out, "model.json"), "w") as f:
        json.dump({"name": f"random-{args.config}", "embed_dim": cfg[0], "image_size": IMAGE, "context": CONTEXT,
                   "random_weights": True, "seed": args.seed}, f, indent=2)
        f.write("\n")


if __name__ == "__main__":
    main()
