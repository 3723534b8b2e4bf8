#!/usr/bin/env python3
"""Damaged copy of a raw frame file (CSV v1) for the "outputs unchanged" checks of docs/benchmarks.md.

  bench/damage_raw_frames.py IN OUT [LINES]

The first LINES lines (default 200 000) of IN, with about 0.14 % of the data lines damaged, seeded
(random.seed(15)), one of four ways each: a value made malformed ('x' inserted), a character changed
(the CRC fails), the line cut short, or a blank line put before it. Prints how many were damaged.
"""
import random
import sys

src, dst = sys.argv[1], sys.argv[2]
limit = int(sys.argv[3]) if len(sys.argv) > 3 else 200000
random.seed(15)
damaged = 0
with open(src) as f, open(dst, "w") as out:
    for i, line in enumerate(f):
        if i >= limit:
            break
        if i > 5 and random.random() < 0.0014:
            kind = random.randint(0, 3)
            if kind == 0:  # a malformed value
                parts = line.rstrip("\n").split(",")
                j = random.randint(1, len(parts) - 2)
                parts[j] = parts[j][:1] + "x" + parts[j][1:]
                line = ",".join(parts) + "\n"
            elif kind == 1:  # a changed character: the CRC fails (or the value is malformed)
                pos = random.randint(25, len(line) - 12)
                c = line[pos]
                line = line[:pos] + (str((int(c) + 1) % 10) if c.isdigit() else "7") + line[pos + 1:]
            elif kind == 2:  # cut short
                line = line[: random.randint(5, len(line) - 2)] + "\n"
            else:  # a blank line before it
                out.write("\n")
            damaged += 1
        out.write(line)
print(damaged)
