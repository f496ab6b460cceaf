#!/usr/bin/env python3
"""Expected CLIP token ids for nodes' tokenizer tests, computed with OpenCLIP's tokenizer
algorithm (ftfy + HTML unescaping + whitespace collapsing + lower case, the byte-level BPE over
bpe_simple_vocab_16e6.txt.gz, start/end tokens, truncation to 77 with the end token last, zero
padding). Needs `pip install ftfy regex`.

    python3 scripts/clip_reference.py VOCAB.txt.gz > nodes/clip/tests/fixtures/clip_tokens.json
"""
import gzip
import html
import json
import sys

import ftfy
import regex


def byte_map():
    bs = list(range(ord("!"), ord("~") + 1)) + list(range(0xA1, 0xAD)) + list(range(0xAE, 0x100))
    cs = bs[:]
    n = 0
    for b in range(256):
        if b not in bs:
            bs.append(b)
            cs.append(256 + n)
            n += 1
    return dict(zip(bs, map(chr, cs)))


def main(vocab_path):
    lines = gzip.open(vocab_path).read().decode("utf-8").split("\n")
    merges = [tuple(l.split()) for l in lines[1 : 49152 - 256 - 2 + 1]]
    bmap = byte_map()
    vocab = list(bmap.values())
    vocab += [v + "</w>" for v in vocab]
    vocab += ["".join(m) for m in merges]
    vocab += ["<start_of_text>", "<end_of_text>"]
    enc = {v: i for i, v in enumerate(vocab)}
    ranks = {m: i for i, m in enumerate(merges)}
    pat = regex.compile(r"<start_of_text>|<end_of_text>|'s|'t|'re|'ve|'m|'ll|'d|[\p{L}]+|[\p{N}]|[^\s\p{L}\p{N}]+", regex.IGNORECASE)

    def bpe(token):
        word = list(token[:-1]) + [token[-1] + "</w>"]
        while len(word) > 1:
            pairs = [(ranks.get((word[i], word[i + 1]), 1 << 30), i) for i in range(len(word) - 1)]
            rank, _ = min(pairs)
            if rank == 1 << 30:
                break
            a, b = merges[rank]
            out, i = [], 0
            while i < len(word):
                if i + 1 < len(word) and word[i] == a and word[i + 1] == b:
                    out.append(a + b)
                    i += 2
                else:
                    out.append(word[i])
                    i += 1
            word = out
        return [enc[w] for w in word]

    def tokenize(text):
        t = ftfy.fix_text(text)
        t = html.unescape(html.unescape(t)).strip()
        t = regex.sub(r"\s+", " ", t).strip().lower()
        ids = [49406]
        for tok in regex.findall(pat, t):
            ids += bpe("".join(bmap[b] for b in tok.encode("utf-8")))
        ids.append(49407)
        if len(ids) > 77:
            ids = ids[:77]
            ids[-1] = 49407
        return ids + [0] * (77 - len(ids))

    texts = [
        "wood", "metal", "oak wood", "stainless steel", "ABS plastic",
        "a small side table with a wooden top and four thin steel legs",
        "Hello,   WORLD!!  It's a test's case.", "polypropylene (PP) 905 kg/m^3",
        "caf\u00e9 cr\u00e8me na\u00efve", "\u201ccurly quotes\u201d and \u2018single\u2019", "tom &amp; jerry &lt;3",
        "\uff26\uff55\uff4c\uff4c\uff57\uff49\uff44\uff54\uff48 letters", "\u6728\u88fd\u306e\u6905\u5b50", "emoji \U0001F600 ok",
        "x" * 10 + " " + " ".join(["word"] * 100),
    ]
    json.dump([{"text": t, "ids": tokenize(t)} for t in texts], sys.stdout, ensure_ascii=False, indent=0)


if __name__ == "__main__":
    main(sys.argv[1])
