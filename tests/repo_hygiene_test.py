"""The repository stays small enough to clone: no git-tracked file over 5 MiB outside model/weights/
(the shipped weights). Experiment checkpoints (training/checkpoints/), datasets and run outputs
belong in git-ignored folders, not in the tree (docs/training.md#re-making-a-checkpoint).

usage: /usr/bin/python3 tests/repo_hygiene_test.py [REPO_ROOT]
Exit 0: pass; 1: a large file is tracked; 77: skipped (the source folder is not a git checkout).
"""
import os
import subprocess
import sys

LIMIT = 5 * 1024 * 1024
ALLOWED = ("model/weights/",)
SKIP = 77


def main():
    root = os.path.abspath(sys.argv[1] if len(sys.argv) > 1 else os.path.join(os.path.dirname(__file__), ".."))
    try:
        top = subprocess.run(["git", "-C", root, "rev-parse", "--show-toplevel"], capture_output=True,
                             text=True, check=True).stdout.strip()
        out = subprocess.run(["git", "-C", root, "ls-files", "-z"], capture_output=True, check=True).stdout
    except (OSError, subprocess.CalledProcessError):
        print(f"skipped: {root} is not a git checkout (or git is missing), so there is no list of tracked files")
        return SKIP
    if os.path.realpath(top) != os.path.realpath(root):
        print(f"skipped: {root} is not the top of a git checkout (that is {top})")
        return SKIP
    names = [n.decode("utf-8", "surrogateescape") for n in out.split(b"\0") if n]
    large = []
    for name in names:
        path = os.path.join(root, name)
        if not os.path.isfile(path) or os.path.islink(path):
            continue   # deleted in the working tree, or a link
        size = os.path.getsize(path)
        if size > LIMIT and not name.startswith(ALLOWED):
            large.append((size, name))
    for size, name in sorted(large, reverse=True):
        print(f"tracked file over {LIMIT // (1024 * 1024)} MiB outside {', '.join(ALLOWED)}: {name} "
              f"({size / 1024 / 1024:.1f} MiB); keep it out of git (.gitignore) and say how to re-make or fetch it")
    print(f"{len(names)} tracked files checked, {len(large)} over the limit")
    return 1 if large else 0


if __name__ == "__main__":
    sys.exit(main())
