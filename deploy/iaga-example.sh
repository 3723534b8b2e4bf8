#!/usr/bin/env bash
# The README's first command ends here until `moura demo` exists: it generates a year of synthetic
# one-minute IAGA-2002 data (San Pablo-Toledo-like, with gaps), times reading it, and runs the
# IAGA-2002 tools on it. Everything is written under ./var/example.
set -euo pipefail
build=${1:-build}
out=var/example
mkdir -p "$out"
file=$out/spt2013dmin.min

echo "== generate a year of one-minute data and time reading it (bench_iaga_read)"
"$build/bench/bench_iaga_read" --repeat 5 --keep "$file"

echo "== moura iaga info"
"$build/moura" iaga info "$file"

echo "== moura iaga dump --frame xyz --format csv (first records)"
"$build/moura" iaga dump --frame xyz --format csv "$file" | head -n 4

echo "== moura iaga convert: written back identical"
"$build/moura" iaga convert "$file" --out "$out/copy.min"
cmp "$file" "$out/copy.min" && echo "identical: $file and $out/copy.min"
