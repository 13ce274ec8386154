"""Every number the README states as a result appears in the file its command writes.

The README marks each claim with an HTML comment after it, invisible when rendered:

    ... 0.838 [0.744, 0.937] ... <!-- source: docs/results/protocol/shipped_i80t-test_ddpm.json.md -->

A marker covers the text from the previous marker (or the start of its section) up to itself, and
may name several files (comma-separated); FILE#heading-anchor limits a markdown page to that
heading's section (for a measurement that a doc page states rather than a results file). Every measured number in that text, each decimal number
(0.838, 21.3, +0.011, the two ends of 3.1–3.6×) and each whole number given in ms, MiB or ×, must
be found in one of the marker's files, at the README's precision: 0.838 matches 0.8381 or 0.838,
21.3 matches 21.27, but 0.839 does not match 0.838. Numbers inside `code spans`, link targets
and the markers themselves are not claims and are skipped.

In the Results section every such number must have a marker (text after the section's last marker
may not contain one); elsewhere only marked text is checked. Each source file must exist and be
cited (it or its folder) from a page under docs/, so that nobody deletes it as unused.

usage: python3 tests/readme_numbers_test.py [REPO_ROOT]
"""
import os
import re
import sys
from decimal import Decimal, ROUND_HALF_EVEN, ROUND_HALF_UP

ROOT = os.path.abspath(sys.argv[1] if len(sys.argv) > 1 else os.path.join(os.path.dirname(__file__), ".."))
MARKER = re.compile(r"<!--\s*source:\s*(.*?)\s*-->", re.S)
CHECKED_SECTION = "Results"  # unmarked numbers are an error here
# A decimal number, or a whole number followed by a unit of a measurement.
CLAIM = re.compile(r"(?<![\w.])(\d+\.\d+|\d+(?=\s?(?:ms|MiB|×)))(?![\w.]*\d)")
FILE_NUMBER = re.compile(r"\d+(?:\.\d+)?(?:e[-+]?\d+)?")


def strip_non_claims(text):
    """Code spans, link targets and identifiers such as DDPM-200 or AVX-512 are not claims."""
    text = re.sub(r"`[^`]*`", " ", text)
    text = re.sub(r"\]\([^)]*\)", "]", text)
    text = re.sub(r"\b[A-Za-z][\w]*-\d+\b", " ", text)  # DDIM-20, US-101, x86-64
    return text


def claims(text):
    return CLAIM.findall(strip_non_claims(text))


def slug(heading):
    text = re.sub(r"`", "", heading.strip().lower())
    return re.sub(r"[^\w\- ]", "", text).replace(" ", "-")


def file_numbers(path, anchor=""):
    """The numbers of a file, or with an anchor only those of that heading's section."""
    with open(path, encoding="utf-8", errors="replace") as f:
        text = f.read()
    if anchor:
        found = None
        for m in re.finditer(r"^(#+)\s+(.*)$", text, flags=re.M):
            if found is None and slug(m.group(2)) == anchor:
                found = (m.end(), len(m.group(1)))
            elif found is not None and len(m.group(1)) <= found[1]:
                text = text[found[0]:m.start()]
                break
        else:
            if found is None:
                return None
            text = text[found[0]:]
    return [Decimal(m) for m in FILE_NUMBER.findall(text)]


def matches(claim, values):
    """True if some value rounds to the claim at the claim's number of decimals."""
    want = Decimal(claim)
    quantum = Decimal(1).scaleb(want.as_tuple().exponent)
    for v in values:
        for mode in (ROUND_HALF_UP, ROUND_HALF_EVEN):
            if v.quantize(quantum, rounding=mode) == want:
                return True
    return False


def sections(readme):
    """(title, body) for each ## section."""
    parts = re.split(r"^## +(.*)$", readme, flags=re.M)
    return [("", parts[0])] + list(zip(parts[1::2], parts[2::2]))


def cited(source, docs_text):
    """The file by its path (from the root or from docs/), or its folder written as a folder."""
    rel = source[len("docs/"):]
    folder = os.path.dirname(source) + "/"
    return any(c in docs_text for c in (source, rel, folder, folder[len("docs/"):]))


def main():
    readme = open(os.path.join(ROOT, "README.md"), encoding="utf-8").read()
    docs_text = ""
    for top, _, names in os.walk(os.path.join(ROOT, "docs")):
        if os.path.relpath(top, ROOT).startswith(os.path.join("docs", "results")):
            continue
        for n in names:
            if n.endswith(".md"):
                docs_text += open(os.path.join(top, n), encoding="utf-8").read()
    errors, checked, markers = [], 0, 0
    for title, body in sections(readme):
        pos = 0
        for m in MARKER.finditer(body):
            markers += 1
            segment = body[pos:m.start()]
            pos = m.end()
            sources = [s.strip() for s in m.group(1).split(",") if s.strip()]
            values = []
            for source in sources:
                s, _, anchor = source.partition("#")
                full = os.path.join(ROOT, s)
                if not os.path.isfile(full):
                    errors.append(f"README ({title}): source {s} does not exist")
                    continue
                if not s.endswith("README.md") and s.startswith("docs/results/") and not cited(s, docs_text):
                    errors.append(f"README ({title}): source {s} is cited by no page under docs/")
                found = file_numbers(full, anchor)
                if found is None:
                    errors.append(f"README ({title}): source {source}: no such heading")
                    continue
                values += found
            for c in claims(segment):
                checked += 1
                if not matches(c, values):
                    context = " ".join(segment.split())[-120:]
                    errors.append(f"README ({title}): {c} is in none of {', '.join(sources)} (…{context})")
        if title == CHECKED_SECTION:
            rest = claims(body[pos:])
            if rest:
                errors.append(f"README ({title}): numbers without a <!-- source: FILE --> marker after them: {rest}")
    if markers == 0:
        errors.append("README: no <!-- source: FILE --> markers found")
    for e in errors:
        print(e)
    print(f"{markers} markers, {checked} numbers checked, {len(errors)} errors")
    return 1 if errors else 0


if __name__ == "__main__":
    sys.exit(main())
