"""Splits the data.transportation.gov NGSIM CSV export (one file, 25 columns, every site and period)
into one CSV per recording period, which build_dataset takes as one period each (its vehicle-id
split, 70 / 10 / 20 %, is per input file, because vehicle ids restart in every period).

Periods are told apart by their time origin, Global_Time - 100 ms x Frame_ID: constant within a
period (frames are 0.1 s apart from the period's start) and 15 minutes or more apart between
periods of a site, while consecutive periods (US-101 07:50, 08:05, 08:20) are contiguous in time.

usage: split_ngsim_periods.py EXPORT.csv OUT_DIR [--locations us-101,i-80] [--expect N]
Writes OUT_DIR/LOCATION-pK.csv (K = 1, 2, ... in time order, same header) and OUT_DIR/periods.json.
Two passes over the file, line by line: memory stays small whatever the export's size.
"""
import argparse
import collections
import datetime
import json
import os
import sys

GAP_MS = 60_000   # origins closer than this are one period (jitter is a frame or so)


def columns(header, path):
    names = [n.strip() for n in header.rstrip("\r\n").split(",")]
    if len(names) != 25:
        sys.exit(f"{path}: header has {len(names)} columns, expected the export's 25")
    need = ("Vehicle_ID", "Frame_ID", "Global_Time", "Location")
    missing = [n for n in need if n not in names]
    if missing:
        sys.exit(f"{path}: header lacks {missing}")
    return [names.index(n) for n in need]


def origin_ms(fields, col_frame, col_time):
    """-> period origin in ms, or None for a row whose numbers do not parse."""
    try:
        return int(float(fields[col_time])) - 100 * int(float(fields[col_frame]))
    except (ValueError, IndexError):
        return None


def kept_rows(path, keep):
    """Yields (header, line, location, origin ms or None) for every row of a kept location."""
    with open(path) as f:
        header = f.readline()
        _, col_frame, col_time, col_loc = columns(header, path)
        for line in f:
            fields = line.split(",")
            loc = fields[col_loc].strip() if len(fields) > col_loc else ""
            if loc in keep:
                yield header, line, loc, origin_ms(fields, col_frame, col_time)


def find_periods(path, keep):
    """Pass 1: location -> sorted list of (first origin, last origin) clusters, rows skipped."""
    seen = collections.defaultdict(set)
    skipped = 0
    for _, _, loc, o in kept_rows(path, keep):
        if o is None:
            skipped += 1
            continue
        seen[loc].add(o // 1000)
    periods = {}
    for loc, secs in seen.items():
        clusters = []
        for s in sorted(secs):
            if clusters and (s - clusters[-1][1]) * 1000 <= GAP_MS:
                clusters[-1][1] = s
            else:
                clusters.append([s, s])
        periods[loc] = clusters
    return periods, skipped


def period_of(periods, loc, origin):
    for k, (lo, hi) in enumerate(periods[loc]):
        if lo <= origin // 1000 <= hi:
            return k
    return None


def write_periods(path, out_dir, periods, keep):
    """Pass 2: every kept row, unchanged, into its period's file; -> rows per (loc, k)."""
    files, rows = {}, collections.Counter()
    try:
        for header, line, loc, o in kept_rows(path, keep):
            k = None if o is None else period_of(periods, loc, o)
            if k is None:
                continue
            if (loc, k) not in files:
                files[(loc, k)] = open(os.path.join(out_dir, f"{loc}-p{k + 1}.csv"), "w")
                files[(loc, k)].write(header)
            files[(loc, k)].write(line if line.endswith("\n") else line + "\n")
            rows[(loc, k)] += 1
    finally:
        for fh in files.values():
            fh.close()
    return rows


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("export")
    ap.add_argument("out_dir")
    ap.add_argument("--locations", default="us-101,i-80", help="the paper's two sites by default")
    ap.add_argument("--expect", type=int, default=0, help="fail unless this many periods are found")
    a = ap.parse_args()
    keep = set(a.locations.split(","))
    os.makedirs(a.out_dir, exist_ok=True)
    periods, skipped = find_periods(a.export, keep)
    rows = write_periods(a.export, a.out_dir, periods, keep)
    listing = []
    for loc in sorted(periods):
        for k, (lo, hi) in enumerate(periods[loc]):
            start = datetime.datetime.fromtimestamp(lo, datetime.timezone.utc).isoformat()
            listing.append({"file": f"{loc}-p{k + 1}.csv", "location": loc, "origin_utc": start, "rows": rows[(loc, k)]})
            print(f"{loc}-p{k + 1}.csv: origin {start}, {rows[(loc, k)]} rows")
    with open(os.path.join(a.out_dir, "periods.json"), "w") as f:
        json.dump({"source": os.path.basename(a.export), "rows_unparsed": skipped, "periods": listing}, f, indent=1)
    if skipped:
        print(f"{skipped} rows with unparsable Frame_ID or Global_Time left out")
    if a.expect and len(listing) != a.expect:
        sys.exit(f"found {len(listing)} periods in {sorted(keep)}, expected {a.expect}")


if __name__ == "__main__":
    main()
