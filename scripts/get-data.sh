#!/usr/bin/env bash
# Fetches the two real NGSIM files the scripts and tests use (docs/data.md), converts them to the
# NGSIM raw text layout where the public source has another one, and checks each file's SHA-256.
#
# usage: scripts/get-data.sh [--from DIR] [--out DIR] [--force]
#   --from DIR  copy from a local mirror folder holding the finished files (offline), e.g.
#               ../shared/data/ngsim beside the checkout
#   --out DIR   where the files go (default data/real/ in the checkout, git-ignored; the scripts
#               and tests look there first, then in ../shared/data/ngsim)
#   --force     fetch again even where a file with the right checksum is present
# Without --from it downloads from the public sources (network; needs curl or wget, and for the
# I-80 file python3-scipy or python3-h5py to read the .mat): untested on the project's machines,
# which have no internet. A file whose checksum differs is refused and not written.
set -euo pipefail
repo=$(cd "$(dirname "$0")/.." && pwd)
py=/usr/bin/python3
from="" out="$repo/data/real" force=0
while [ $# -gt 0 ]; do
  case "$1" in
    --from) from=${2:?--from needs a folder}; shift 2 ;;
    --out) out=${2:?--out needs a folder}; shift 2 ;;
    --force) force=1; shift ;;
    -h|--help) sed -n '2,14p' "$0" | sed 's/^# \{0,1\}//'; exit 0 ;;
    *) echo "get-data.sh: unknown argument '$1' (see --help)" >&2; exit 2 ;;
  esac
done

US101=us101-trajectories-0750am-0805am-subset.txt
I80=i80-coifman-li-2017-camera6-0400pm-0410pm.txt
# The published checksums (the mirror's SHA256SUMS): a mirror cannot vouch for itself.
declare -A SHA256=(
  [$US101]=7053b31a8ee70e56769da0a8c416ce5e7be9d0ccee05a21f58c08b6b0de29a97
  [$I80]=45fc5d3b0b4305dc3da7d8a7f963888900eaa35ffb6a6db72598daa34774c6e9
)
# Public sources (docs/data.md#real-ngsim-files): a per-vehicle metric copy of the US-101 data,
# pinned to the commit the subset was converted from, and the Coifman and Li (2017) .mat file.
US101_URL=https://github.com/chenshimao/NGSIM-FORECASTING-WITH-LSTM/archive/4cbcb8b4e76a6755bbc09abca75c51297b2886bf.tar.gz
US101_DIR="ngsim_data/部分数据"
I80_URL=https://github.com/hchen549/CAVH/raw/HEAD/data/CoifmanAndLi2017.mat

mkdir -p "$out"
tmp=$(mktemp -d "$out/.get-data.XXXXXX")
trap 'rm -rf "$tmp"' EXIT

sha() { sha256sum "$1" | cut -d' ' -f1; }

download() {   # URL FILE
  echo "downloading $1"
  if command -v curl >/dev/null; then curl -fL --retry 3 -o "$2" "$1"
  elif command -v wget >/dev/null; then wget -q -O "$2" "$1"
  else echo "get-data.sh: neither curl nor wget is installed" >&2; return 1; fi
}

# US-101: one CSV per vehicle in metres (local_x, local_y, v_Vel, v_Acc, Space_Headway) -> the
# raw layout in feet, the 07:50-08:05 period only (the copy mixes periods); Lane_ID from Local_X
# with 12 ft lanes; the columns the copy lacks are 0.
convert_us101() {   # SOURCE_DIR OUT_FILE
  "$py" - "$1" "$2" <<'EOF'
import csv, glob, math, os, sys
src, out = sys.argv[1], sys.argv[2]
FT = 0.3048
PERIOD_FRAME0_MS = 1118846978900   # Global_Time of frame 0 of the 07:50-08:05 period
def num(s):
    return float(s) if s not in ("", None) else 0.0
rows = []
for path in glob.glob(os.path.join(src, "*.csv")):
    with open(path, newline="") as f:
        for r in csv.DictReader(f):
            if int(r["Global_Time"]) - 100 * int(r["Frame_ID"]) != PERIOD_FRAME0_MS:
                continue   # a vehicle of another 15-minute period (ids restart in each)
            x, y = num(r["local_x(m)"]) / FT, num(r["local_y(m)"]) / FT
            lane = min(5, max(1, int(math.floor(x / 12.0)) + 1))
            rows.append((int(r["Vehicle_ID"]), int(r["Frame_ID"]), int(r["Total_Frames"]), int(r["Global_Time"]),
                         x, y, num(r["v_Vel(m)"]) / FT, num(r["v_Acc(m)"]) / FT, lane,
                         num(r["Space_Headway(m)"]) / FT, num(r["Time_Headway"])))
if not rows:
    sys.exit(f"no per-vehicle CSV files in {src}")
rows.sort(key=lambda r: (r[0], r[1]))
with open(out, "w") as f:
    for v, fr, tot, t, x, y, vel, acc, lane, sh, th in rows:
        f.write(f"{v} {fr} {tot} {t} {x:.3f} {y:.3f} 0 0 0 0 0 {vel:.2f} {acc:.2f} {lane} 0 0 {sh:.2f} {th:.2f}\n")
print(f"{len(rows)} rows, {len({r[0] for r in rows})} vehicles")
EOF
}

# I-80: the re-extracted NGSIM matrix (variable `data`, NGSIM raw columns, feet), frames 1-6000;
# the source has lanes, not lateral positions: Local_X is the lane centre (12 ft lanes; the ramp,
# Lane_ID 9, as a seventh lane) with each lane change smoothed by a 4 s Hann window (40 taps).
convert_i80() {   # MAT_FILE OUT_FILE
  "$py" - "$1" "$2" <<'EOF'
import sys
import numpy as np
mat, out = sys.argv[1], sys.argv[2]
try:
    from scipy.io import loadmat
    data = np.asarray(loadmat(mat)["data"], dtype=float)
except NotImplementedError:          # a MATLAB v7.3 file is HDF5
    import h5py
    with h5py.File(mat, "r") as f:
        data = np.asarray(f["data"], dtype=float).T
except ImportError:
    sys.exit("reading the .mat needs python3-scipy (or python3-h5py): apt-get install python3-scipy")
data = data[(data[:, 1] >= 1) & (data[:, 1] <= 6000)]
data = data[np.lexsort((data[:, 1], data[:, 0]))]
w = np.hanning(42)
w /= w.sum()
half = len(w) // 2
ids = data[:, 0]
starts = np.r_[0, np.flatnonzero(np.diff(ids)) + 1, len(data)]
with open(out, "w") as f:
    for a, b in zip(starts[:-1], starts[1:]):
        d = data[a:b]
        lane = d[:, 13].astype(int)
        centre = (np.where(lane == 9, 7, lane) - 0.5) * 12.0   # the ramp lane 9 lies beside lane 6
        padded = np.r_[np.full(half, centre[0]), centre, np.full(len(w) - 1 - half, centre[-1])]
        x = np.convolve(padded, w, mode="valid")
        for r, xi, ln in zip(d, x, lane):
            f.write(f"{int(r[0])} {int(r[1])} {b - a} 0 {xi:.3f} {r[5]:.3f} 0.000 0.000 15.0 6.0 2 "
                    f"{r[11]:.2f} {r[12]:.2f} {ln} {int(r[14])} {int(r[15])} 0.00 0.00\n")
print(f"{len(data)} rows, {len(starts) - 1} vehicles")
EOF
}

fetch() {   # NAME TMP_FILE
  local name=$1 file=$2
  if [ -n "$from" ]; then
    [ -f "$from/$name" ] || { echo "get-data.sh: $from/$name is missing" >&2; return 1; }
    cp "$from/$name" "$file"
  elif [ "$name" = "$US101" ]; then
    download "$US101_URL" "$tmp/us101.tar.gz"
    tar -C "$tmp" -xzf "$tmp/us101.tar.gz"
    convert_us101 "$(echo "$tmp"/NGSIM-FORECASTING-WITH-LSTM-*/"$US101_DIR")" "$file"
  else
    download "$I80_URL" "$tmp/CoifmanAndLi2017.mat"
    convert_i80 "$tmp/CoifmanAndLi2017.mat" "$file"
  fi
}

failed=0
for name in "$US101" "$I80"; do
  want=${SHA256[$name]}
  if [ $force -eq 0 ] && [ -f "$out/$name" ] && [ "$(sha "$out/$name")" = "$want" ]; then
    echo "$name: present, checksum OK"
    continue
  fi
  if ! fetch "$name" "$tmp/$name"; then failed=1; continue; fi
  got=$(sha "$tmp/$name")
  if [ "$got" != "$want" ]; then
    echo "get-data.sh: $name: SHA-256 checksum mismatch: got $got, expected $want; not written" >&2
    failed=1
    continue
  fi
  mv -f "$tmp/$name" "$out/$name"
  echo "$name: checksum OK -> $out/$name"
done
exit $failed
