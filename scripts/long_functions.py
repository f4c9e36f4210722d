#!/usr/bin/env python3
"""List functions in src/ longer than a limit (default 150 lines, counted after `cargo fmt`).

    python3 scripts/long_functions.py [LIMIT]

A function runs from its `fn` line to the line of its closing brace; closures count as part of the
function that holds them. Exits 1 when any function is over the limit.
"""
import pathlib
import re
import sys

FN = re.compile(r"^\s*(pub(\([^)]*\))?\s+)?(const\s+)?(async\s+)?(unsafe\s+)?(extern\s+\"C\"\s+)?fn\s+(\w+)")


def strip(line: str) -> str:
    """The line without string literals, char literals and // comments (good enough for braces)."""
    line = re.sub(r'"(\\.|[^"\\])*"', '""', line)
    line = re.sub(r"'(\\.|[^'\\])'", "''", line)
    return line.split("//", 1)[0]


def functions(path: pathlib.Path):
    lines = path.read_text().splitlines()
    i = 0
    while i < len(lines):
        m = FN.match(lines[i])
        if not m:
            i += 1
            continue
        depth, opened, j = 0, False, i
        while j < len(lines):
            s = strip(lines[j])
            if not opened and ";" in s and "{" not in s:
                break  # a declaration without a body (trait method)
            for ch in s:
                if ch == "{":
                    depth += 1
                    opened = True
                elif ch == "}":
                    depth -= 1
            if opened and depth == 0:
                yield m.group(7), i + 1, j - i + 1
                break
            j += 1
        i += 1


def main() -> int:
    limit = int(sys.argv[1]) if len(sys.argv) > 1 else 150
    root = pathlib.Path(__file__).resolve().parent.parent / "src"
    long = []
    for path in sorted(root.rglob("*.rs")):
        for name, line, n in functions(path):
            if n > limit:
                long.append((n, f"{path.relative_to(root.parent)}:{line}", name))
    for n, where, name in sorted(long, reverse=True):
        print(f"{n:5} {where} {name}")
    return 1 if long else 0


if __name__ == "__main__":
    sys.exit(main())
