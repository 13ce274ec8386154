"""The repository's documentation is complete on its own: every relative link in README.md and
docs/*.md points to a file that exists (and, with #anchor, to a heading of that page), every
docs/<page>.md#<anchor> cited in a code comment resolves, and nothing cites the design notes
(MODEL.md, DATA.md, SERVING.md, ARCHITECTURE.md) that are not part of the repository.

usage: python3 tests/docs_links_test.py [REPO_ROOT]
"""
import os
import re
import subprocess
import sys

ROOT = os.path.abspath(sys.argv[1] if len(sys.argv) > 1 else os.path.join(os.path.dirname(__file__), ".."))
EXTERNAL_NOTES = re.compile(r"(?<![\w/.-])(MODEL|DATA|SERVING|ARCHITECTURE)\.md")
LINK = re.compile(r"\]\(([^)\s]+)\)")
CITATION = re.compile(r"\bdocs/([\w.-]+\.md)(?:#([\w-]+))?")


def slug(heading):
    """GitHub's anchor for a heading: lower case, punctuation dropped, spaces to hyphens."""
    text = re.sub(r"`", "", heading.strip().lower())
    text = re.sub(r"[^\w\- ]", "", text)
    return text.replace(" ", "-")


def anchors(path):
    seen, out = {}, set()
    in_code = False
    for line in open(path, encoding="utf-8"):
        if line.startswith("```"):
            in_code = not in_code
        m = None if in_code else re.match(r"#+\s+(.*)", line)
        if m:
            s = slug(m.group(1))
            n = seen.get(s, 0)
            seen[s] = n + 1
            out.add(s if n == 0 else f"{s}-{n}")
    return out


def tracked_files():
    """The repository's files: git's list in a checkout, else every file outside build folders."""
    try:
        out = subprocess.run(["git", "-C", ROOT, "ls-files"], capture_output=True, text=True, check=True).stdout
        names = out.splitlines()
    except (OSError, subprocess.CalledProcessError):
        names = []
        for top, dirs, found in os.walk(ROOT):
            dirs[:] = [d for d in dirs if not d.startswith((".", "build"))]
            names += [os.path.relpath(os.path.join(top, f), ROOT) for f in found]
    return [f for f in names if os.path.isfile(os.path.join(ROOT, f))]


def main():
    files = tracked_files()
    pages = [f for f in files if f == "README.md" or (f.startswith("docs/") and f.endswith(".md"))]
    errors = []
    for page in pages:
        text = open(os.path.join(ROOT, page), encoding="utf-8").read()
        for link in LINK.findall(text):
            if re.match(r"[a-z]+:", link):
                continue  # http:, https:, mailto:
            path, _, anchor = link.partition("#")
            target = os.path.normpath(os.path.join(os.path.dirname(page), path)) if path else page
            full = os.path.join(ROOT, target)
            if not os.path.exists(full):
                errors.append(f"{page}: link to a missing file: {link}")
            elif anchor and target.endswith(".md") and anchor not in anchors(full):
                errors.append(f"{page}: link to a missing heading: {link}")
    for f in files:
        if f.startswith("docs/results/") or f.endswith((".safetensors", ".png", ".svg", ".json", ".txt")):
            continue
        try:
            text = open(os.path.join(ROOT, f), encoding="utf-8").read()
        except UnicodeDecodeError:
            continue
        for n, line in enumerate(text.splitlines(), 1):
            if EXTERNAL_NOTES.search(line) and f != "tests/docs_links_test.py":
                errors.append(f"{f}:{n}: cites a design note that is not in the repository: {line.strip()}")
            for page, anchor in CITATION.findall(line):
                full = os.path.join(ROOT, "docs", page)
                if not os.path.exists(full):
                    errors.append(f"{f}:{n}: cites a missing page docs/{page}")
                elif anchor and anchor not in anchors(full):
                    errors.append(f"{f}:{n}: cites a missing heading docs/{page}#{anchor}")
    for e in errors:
        print(e)
    print(f"{len(pages)} pages, {len(files)} files checked, {len(errors)} broken references")
    return 1 if errors else 0


if __name__ == "__main__":
    sys.exit(main())
