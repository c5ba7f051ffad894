#!/usr/bin/python3
"""Lists the function bodies in C++ sources longer than a limit (the style rule: at most ~80 lines).

  /usr/bin/python3 scripts/long_functions.py [--limit 80] [DIR_OR_FILE ...]     (default: src/core src/comm)

A function is a '{' that closes a line ending a signature ')' (optionally followed by const/override/noexcept or a
constructor's initialiser list) at namespace or class depth; its length counts the lines from the signature's first
line to the closing '}'. Comments and string literals are blanked first so braces inside them do not count.
"""
import argparse
import os
import re
import sys

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def blank(text):
    # Blank comments and string/char literals, keeping newlines so line numbers stay.
    out, i, n = [], 0, len(text)
    while i < n:
        if text.startswith("//", i):
            j = text.find("\n", i)
            j = n if j < 0 else j
            out.append(" " * (j - i))
            i = j
        elif text.startswith("/*", i):
            j = text.find("*/", i + 2)
            j = n if j < 0 else j + 2
            out.append("".join(c if c == "\n" else " " for c in text[i:j]))
            i = j
        elif text[i] in "\"'":
            q, j = text[i], i + 1
            while j < n and text[j] != q:
                j += 2 if text[j] == "\\" else 1
            out.append(q + " " * (j - i - 1) + q)
            i = j + 1
        else:
            out.append(text[i])
            i += 1
    return "".join(out)


HEAD = re.compile(r"\)\s*(const\s*)?(override\s*)?(noexcept\s*)?(->\s*[\w:<>]+\s*)?(:[^;{}]*)?$")
NOT_FUNCTION = re.compile(r"\b(if|for|while|switch|catch|namespace|class|struct|enum|union)\b")


def functions(path):
    text = blank(open(path, encoding="utf-8").read())
    lines = text.split("\n")
    depth, scope, found = 0, [], []  # scope: per open brace, "function", "block" or "scope"
    for lineno, line in enumerate(lines, 1):
        for col, c in enumerate(line):
            if c == "{":
                before = text_before(lines, lineno, col)
                inside = any(s[0] == "function" for s in scope)
                kind = "scope"
                if not inside and HEAD.search(before) and not NOT_FUNCTION.search(last_statement(before)):
                    kind = "function"
                elif inside:
                    kind = "block"
                scope.append((kind, signature_start(lines, lineno, col), last_statement(before)))
            elif c == "}" and scope:
                kind, start, head = scope.pop()
                if kind == "function":
                    name = re.search(r"([~\w:]+)\s*\($", head.split("(")[0] + "(")
                    found.append((lineno - start + 1, start, name.group(1) if name else head[:40]))
    return found


def text_before(lines, lineno, col):
    return "\n".join(lines[max(0, lineno - 8):lineno - 1] + [lines[lineno - 1][:col]]).rstrip()


def last_statement(before):
    return re.split(r"[;{}]", before)[-1].strip()


def signature_start(lines, lineno, col):
    # The signature starts after the last blank line or line ending in ';', '{' or '}' above the brace.
    k = lineno - 1
    if re.search(r"[;{}]", lines[k][:col]):
        return lineno
    while k > 0 and lines[k - 1].strip() and not re.search(r"[;{}]\s*$", lines[k - 1]) \
            and not lines[k - 1].lstrip().startswith("#"):
        k -= 1
    return k + 1


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--limit", type=int, default=80)
    ap.add_argument("paths", nargs="*", default=[os.path.join(ROOT, "src", "core"), os.path.join(ROOT, "src", "comm")])
    args = ap.parse_args()
    files = []
    for p in args.paths:
        if os.path.isdir(p):
            files += sorted(os.path.join(d, f) for d, _, fs in os.walk(p) for f in fs if f.endswith((".cpp", ".hpp")))
        else:
            files.append(p)
    long = []
    for f in files:
        for length, start, name in functions(f):
            if length > args.limit:
                long.append((length, os.path.relpath(f, ROOT), start, name))
    for length, f, start, name in sorted(long, reverse=True):
        print(f"{length:5d}  {f}:{start}  {name}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
