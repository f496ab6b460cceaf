#!/usr/bin/env python3
"""Expected CLIP-preprocessed pixels for nodes' preprocessing tests, computed as OpenCLIP does
(torchvision on PIL): resize the shorter side to 224 with PIL's bicubic filter, centre-crop
224x224 (offsets int(round((size - 224) / 2))), scale to [0, 1], normalise by CLIP's mean/std.
The test image is a formula both sides compute. Needs `pip install pillow`.

    python3 scripts/clip_preprocess_reference.py > nodes/clip/tests/fixtures/clip_pixels.json
"""
import json

from PIL import Image

MEAN = (0.48145466, 0.4578275, 0.40821073)
STD = (0.26862954, 0.26130258, 0.27577711)


def test_image(w, h):
    img = Image.new("RGB", (w, h))
    px = img.load()
    for y in range(h):
        for x in range(w):
            px[x, y] = ((x * 7 + y * 3) % 256, (x * x + y) % 256, (255 - y * 5 + x // 3) % 256)
    return img


def preprocess(img):
    w, h = img.size
    if w <= h:
        nw, nh = 224, int(224 * h / w)
    else:
        nw, nh = int(224 * w / h), 224
    r = img.resize((nw, nh), Image.BICUBIC)
    left, top = int(round((nw - 224) / 2.0)), int(round((nh - 224) / 2.0))
    c = r.crop((left, top, left + 224, top + 224))
    px = c.load()
    out = []
    for ch in range(3):
        for y in range(224):
            for x in range(224):
                out.append((px[x, y][ch] / 255.0 - MEAN[ch]) / STD[ch])
    return out


cases = []
for (w, h) in [(300, 200), (150, 400), (224, 224)]:
    values = preprocess(test_image(w, h))
    cases.append({"width": w, "height": h, "stride": 101, "values": [round(v, 6) for v in values[::101]]})
print(json.dumps(cases))
