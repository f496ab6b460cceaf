#!/usr/bin/env python3
"""L2-normalised OpenCLIP embeddings computed by torch, with OpenCLIP's own preprocessing and
tokenizer, for comparing n2p's ONNX path against (`N2P_TEST_OPEN_CLIP`, nodes/clip/tests/).
The model is built as scripts/export_open_clip.py builds it: `torch.manual_seed(0)` then
OpenCLIP's initialisation (or --pretrained weights). Prints JSON {"image": [[...]], "text": [[...]]}.

    python3 scripts/open_clip_reference.py --model ViT-B-16 --image a.png --text "a mug" --text wood
"""
import argparse
import json

import open_clip
import torch
from PIL import Image


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--model", required=True)
    ap.add_argument("--pretrained")
    ap.add_argument("--image", action="append", default=[])
    ap.add_argument("--text", action="append", default=[])
    args = ap.parse_args()
    torch.manual_seed(0)
    model, _, preprocess = open_clip.create_model_and_transforms(args.model, pretrained=args.pretrained)
    model.eval()
    tokenizer = open_clip.get_tokenizer(args.model)
    out = {}
    with torch.no_grad():
        if args.image:
            pixels = torch.stack([preprocess(Image.open(p).convert("RGB")) for p in args.image])
            out["image"] = torch.nn.functional.normalize(model.encode_image(pixels), dim=-1).tolist()
        if args.text:
            out["text"] = torch.nn.functional.normalize(model.encode_text(tokenizer(args.text)), dim=-1).tolist()
    print(json.dumps(out))


if __name__ == "__main__":
    main()
