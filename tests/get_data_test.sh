#!/usr/bin/env bash
# scripts/get-data.sh --from MIRROR: the real NGSIM files are copied and their SHA-256 checked, a
# second run finds them present, and a corrupted mirror file is refused with a checksum error
# (and not written) while the intact one still arrives. The network path is not tested here.
# usage: tests/get_data_test.sh [MIRROR_DIR]   (default ../shared/data/ngsim beside the checkout)
# Exit 77 (skipped) when the mirror is absent.
set -euo pipefail
repo=$(cd "$(dirname "$0")/.." && pwd)
mirror=${1:-$repo/../shared/data/ngsim}
us=us101-trajectories-0750am-0805am-subset.txt
i80=i80-coifman-li-2017-camera6-0400pm-0410pm.txt
if [ ! -f "$mirror/$us" ] || [ ! -f "$mirror/$i80" ]; then
  echo "skipped: no NGSIM mirror at $mirror"
  exit 77
fi
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
fail() { echo "FAIL: $*" >&2; exit 1; }

bash "$repo/scripts/get-data.sh" --from "$mirror" --out "$tmp/out" > "$tmp/log1" 2>&1 || { cat "$tmp/log1"; fail "copy from the mirror failed"; }
for f in $us $i80; do
  cmp -s "$mirror/$f" "$tmp/out/$f" || fail "$f: not copied unchanged"
done
grep -q "checksum OK" "$tmp/log1" || fail "no checksum line in: $(cat "$tmp/log1")"

bash "$repo/scripts/get-data.sh" --from "$mirror" --out "$tmp/out" > "$tmp/log2" 2>&1 || fail "second run failed"
[ "$(grep -c "present, checksum OK" "$tmp/log2")" -eq 2 ] || fail "second run did not find both files present: $(cat "$tmp/log2")"

mkdir "$tmp/bad"
cp "$mirror/$us" "$mirror/$i80" "$tmp/bad/"
chmod u+w "$tmp/bad/$us"
printf 'X' | dd of="$tmp/bad/$us" bs=1 seek=100 conv=notrunc status=none   # one byte changed
if bash "$repo/scripts/get-data.sh" --from "$tmp/bad" --out "$tmp/out2" > "$tmp/log3" 2>&1; then
  fail "a corrupted mirror file was accepted"
fi
grep -q "$us: SHA-256 checksum mismatch" "$tmp/log3" || fail "no clear checksum error in: $(cat "$tmp/log3")"
[ ! -e "$tmp/out2/$us" ] || fail "the corrupted file was written"
cmp -s "$mirror/$i80" "$tmp/out2/$i80" || fail "the intact file was not copied beside the refused one"
echo "get-data.sh: mirror copy, re-run and corrupted-file refusal OK"
