#!/usr/bin/env python3
"""Sizes of the production Rust code: files over 500 lines and functions over 120.

How it counts: a file's lines are all its lines (tests live in their own files);
a function runs from its `fn` line to the line of its matching closing brace,
both included, with braces inside strings, chars and comments ignored.
Usage: scripts/sizes.py [--files N] [--fns N] [dirs...]  (default: src python/src)
Exits 1 when anything is over the limits.
"""
import argparse
import pathlib
import re
import sys

FN = re.compile(r"^\s*(pub(\([^)]*\))?\s+)?((const|async|unsafe|extern\s+\"[^\"]*\")\s+)*fn\s+(\w+)")


def strip(line, state):
    """Remove strings, chars and comments from a line; `state` tracks block comments."""
    out = []
    i = 0
    while i < len(line):
        if state["block"]:
            j = line.find("*/", i)
            if j < 0:
                return "".join(out)
            state["block"] = False
            i = j + 2
            continue
        c = line[i]
        if line.startswith("//", i):
            break
        if line.startswith("/*", i):
            state["block"] = True
            i += 2
            continue
        if c == '"':
            i += 1
            while i < len(line) and line[i] != '"':
                i += 2 if line[i] == "\\" else 1
            i += 1
            continue
        if c == "'":
            m = re.match(r"'(\\.|[^\\'])'", line[i:])
            if m:
                i += len(m.group(0))
                continue
        out.append(c)
        i += 1
    return "".join(out)


def functions(path):
    lines = path.read_text().splitlines()
    state = {"block": False}
    code = [strip(l, state) for l in lines]
    for n, l in enumerate(code):
        m = FN.match(l)
        if not m:
            continue
        depth = 0
        opened = False
        for k in range(n, len(code)):
            for ch in code[k]:
                if ch == "{":
                    depth += 1
                    opened = True
                elif ch == "}":
                    depth -= 1
                elif ch == ";" and not opened and depth == 0:
                    break
            else:
                if opened and depth == 0:
                    yield m.group(5), n + 1, k - n + 1
                    break
                continue
            break


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--files", type=int, default=500)
    ap.add_argument("--fns", type=int, default=120)
    ap.add_argument("dirs", nargs="*", default=["src", "python/src"])
    a = ap.parse_args()
    over = 0
    for d in a.dirs:
        for p in sorted(pathlib.Path(d).rglob("*.rs")):
            if p.name == "tests.rs" or "tests" in p.parts:
                continue
            n = len(p.read_text().splitlines())
            if n > a.files:
                print(f"file {p}: {n} lines")
                over += 1
            for name, line, size in functions(p):
                if size > a.fns:
                    print(f"fn {p}:{line} {name}: {size} lines")
                    over += 1
    print(f"{over} over the limits (files > {a.files} lines, functions > {a.fns} lines)")
    return 1 if over else 0


if __name__ == "__main__":
    sys.exit(main())
