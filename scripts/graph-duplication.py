#!/usr/bin/env python3
"""How much of the shipped graphs is copied (issue 29, part 1): the share of the lines of
graphs/*.ron and graphs/lib/*.ron that also appear, verbatim, in another graph file.

A line counts when, trimmed, it is neither blank, nor a comment, nor pure structure (`nodes: [`,
`),`, `Graph(`): what is left is what a person writes and could let drift.

    python3 scripts/graph-duplication.py            # the share, and the copied lines
    python3 scripts/graph-duplication.py --max 0.15 # exit 1 above 15%
"""
import argparse
import pathlib
import re
import sys
from collections import defaultdict

ROOT = pathlib.Path(__file__).resolve().parent.parent
STRUCTURE = re.compile(r"^(?:[A-Za-z_]+\s*:\s*)?(?:[A-Za-z]+\()?[\[\](){},\s]*$")


def counted_lines(path):
    out = []
    for raw in path.read_text().splitlines():
        line = raw.strip()
        if not line or line.startswith("//") or STRUCTURE.match(line):
            continue
        out.append(line)
    return out


def graph_files(root):
    graphs = root / "graphs"
    return sorted(graphs.glob("*.ron")) + sorted((graphs / "lib").glob("*.ron"))


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--max", type=float, help="fail when the copied share is above this")
    ap.add_argument("--root", type=pathlib.Path, default=ROOT)
    ap.add_argument("--quiet", action="store_true", help="print the share only")
    args = ap.parse_args()
    files = {p: counted_lines(p) for p in graph_files(args.root)}
    where = defaultdict(set)
    for p, lines in files.items():
        for line in lines:
            where[line].add(p)
    total = sum(len(v) for v in files.values())
    copied = [(p, line) for p, lines in files.items() for line in lines if len(where[line]) > 1]
    share = len(copied) / total if total else 0.0
    if not args.quiet:
        seen = set()
        for p, line in copied:
            if line in seen:
                continue
            seen.add(line)
            names = ", ".join(sorted(q.relative_to(args.root / "graphs").as_posix() for q in where[line]))
            print(f"{len(where[line])}x  {line[:100]}   [{names}]")
    print(f"graph-duplication: {len(copied)} of {total} counted lines ({share:.1%}) also appear in another graph file, in {len(files)} files")
    if args.max is not None and share > args.max:
        print(f"graph-duplication: above the limit of {args.max:.0%}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
