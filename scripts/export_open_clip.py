#!/usr/bin/env python3
"""Exports any OpenCLIP model to n2p's two-tower ONNX layout (needs torch and open_clip_torch):

    pip install torch open_clip_torch onnx
    python3 scripts/export_open_clip.py --model ViT-B-16 --pretrained datacomp_xl_s13b_b90k \\
        --out "$(n2p models path ViT-B-16/datacomp_xl_s13b_b90k)"

Without --pretrained the weights are OpenCLIP's random initialisation after `torch.manual_seed(0)`
(for tests: no download; `scripts/open_clip_reference.py` builds the same model to compare against).

writes `image.onnx` (f32[N,3,224,224] "image" -> f32[N,D] "embedding"), `text.onnx`
(i64[N,77] "text" -> f32[N,D] "embedding"), the BPE vocabulary and `model.json`. The embeddings
are not normalised (n2p normalises them), as OpenCLIP's encode_image / encode_text return them.
Afterwards `n2p models list` shows the model as exported, and graphs use it by name.
"""
import argparse
import inspect
import json
import os
import shutil

import torch
import open_clip


class ImageTower(torch.nn.Module):
    def __init__(self, model):
        super().__init__()
        self.model = model

    def forward(self, image):
        return self.model.encode_image(image)


class TextTower(torch.nn.Module):
    def __init__(self, model):
        super().__init__()
        self.model = model

    def forward(self, text):
        return self.model.encode_text(text)


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--model", required=True, help="an OpenCLIP architecture, e.g. ViT-B-16")
    ap.add_argument("--pretrained", help="its pretrained tag, e.g. datacomp_xl_s13b_b90k; absent: seed-0 random weights")
    ap.add_argument("--out", required=True)
    ap.add_argument("--opset", type=int, default=18, help="ONNX opset (18: what torch's exporter writes natively)")
    args = ap.parse_args()
    torch.manual_seed(0)
    model, _, _ = open_clip.create_model_and_transforms(args.model, pretrained=args.pretrained)
    model.eval()
    tag = args.pretrained or "random-seed0"
    size = model.visual.image_size
    size = size[0] if isinstance(size, (tuple, list)) else size
    if size != 224:
        raise SystemExit(f"{args.model} takes {size}px images; n2p's preprocessing is CLIP's 224px one")
    os.makedirs(args.out, exist_ok=True)
    image = torch.zeros(2, 3, 224, 224)
    text = open_clip.get_tokenizer(args.model)(["a photo", "of wood"])
    with torch.no_grad():
        dim = model.encode_image(image).shape[-1]
        for name, tower, x in [("image", ImageTower(model), image), ("text", TextTower(model), text)]:
            tmp = os.path.join(args.out, f".{name}.onnx.tmp")
            # One self-contained file per tower (a ViT-B is well under protobuf's 2 GB): n2p's
            # model digests, and so its cache keys, cover exactly these files.
            # The TorchScript exporter where torch still has it: the dynamo one (torch >= 2.9's
            # default) names an inner value `embedding` too, which ONNX Runtime refuses as a
            # duplicate definition of the output.
            params = inspect.signature(torch.onnx.export).parameters
            options = {k: False for k in ("dynamo", "external_data") if k in params}
            torch.onnx.export(tower, (x,), tmp, input_names=[name], output_names=["embedding"],
                              dynamic_axes={name: {0: "N"}, "embedding": {0: "N"}}, opset_version=args.opset, **options)
            os.replace(tmp, os.path.join(args.out, f"{name}.onnx"))
    vocab = os.path.join(os.path.dirname(open_clip.__file__), "bpe_simple_vocab_16e6.txt.gz")
    shutil.copy(vocab, os.path.join(args.out, "bpe_simple_vocab_16e6.txt.gz"))
    with open(os.path.join(args.out, "model.json"), "w") as f:
        json.dump({"name": f"{args.model}/{tag}", "embed_dim": int(dim), "image_size": 224, "context": 77,
                   "random_weights": args.pretrained is None, "exported_by": "scripts/export_open_clip.py"}, f, indent=2)
        f.write("\n")
    print(f"wrote {args.out}: {dim}-d embeddings")


if __name__ == "__main__":
    main()
