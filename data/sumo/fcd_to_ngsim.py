#!/usr/bin/env python3
"""SUMO FCD output -> NGSIM raw trajectory layout (18 whitespace-separated columns, feet, 10 Hz),
so that the project's NGSIM reader and scene builder take simulated traffic unchanged.

Geometry: the site networks run along +x with the median-side road edge at y = 0 and lanes to
the right (negative y), so NGSIM Local_Y (longitudinal, from the start of the observed section)
is x - observed_x[0] and Local_X (lateral, from the median edge) is -y. SUMO's position is the
front bumper centre, as NGSIM's is.

Columns written: Vehicle_ID Frame_ID Total_Frames Global_Time Local_X Local_Y Global_X Global_Y
v_Length v_Width v_Class v_Vel v_Acc Lane_ID Preceding Following Space_Headway Time_Headway.
Vehicle ids are numbered in order of entry into the observed section (as NGSIM's roughly are);
rows are sorted by vehicle then frame. Rows before --begin seconds (the warm-up) are dropped.

Lane_ID comes from the lateral position before the observation effects are added (SUMO's lane),
so wander does not create spurious lane changes in that column.

usage: fcd_to_ngsim.py --fcd FCD.xml --routes ROUTES.xml --site SITE_DIR --begin 180
                       [--observation drivers.json --seed 11] --out FILE.txt
"""
import argparse
import json
import os
import sys
import time
import xml.etree.ElementTree as ET

import numpy as np

FT = 0.3048
NGSIM_CLASS = {"passenger": 2, "truck": 3, "motorcycle": 1}
# Arbitrary state-plane-like origin (feet) for Global_X/Y, so those columns look like NGSIM's.
GLOBAL_ORIGIN_FT = (6451000.0, 1873000.0)
GLOBAL_TIME_ORIGIN_MS = 1118846980200  # 2005-06-15, the day US-101 was recorded


def vehicle_types(routes_file):
    """type id -> (length m, width m, NGSIM class) from the route file's vTypes."""
    out = {}
    for _, el in ET.iterparse(routes_file):
        if el.tag == "vType":
            out[el.get("id")] = (float(el.get("length", 5.0)), float(el.get("width", 1.8)),
                                 NGSIM_CLASS.get(el.get("vClass", "passenger"), 2))
    return out


def lane_id(lane, y, site):
    """NGSIM Lane_ID: 1 = median lane. Ramps have fixed ids (site.json); elsewhere the lane is
    found from the lateral position, which also covers SUMO's junction-internal lanes."""
    edge = lane.rsplit("_", 1)[0]
    if edge in site.get("ramp_lanes", {}):
        return site["ramp_lanes"][edge]
    return int(-y // site["lateral_lane_width"]) + 1


def split_at_jumps(a):
    """SUMO teleports a vehicle that has been stuck for minutes: it vanishes and reappears
    further on. A real track never jumps, so a jump (or a missing frame) ends the track and the
    rest becomes a new vehicle. Ids are renumbered 1.. in the old order; Preceding/Following
    are remapped to the segment present at that frame (or 0)."""
    same = a[1:, 0] == a[:-1, 0]
    step = np.hypot(a[1:, 2] - a[:-1, 2], a[1:, 3] - a[:-1, 3])
    limit = np.maximum(5.0, 0.2 * np.maximum(a[1:, 7], a[:-1, 7]))   # 2x the distance 0.1 s allows
    cut = ~same | (step > limit) | (a[1:, 1] - a[:-1, 1] != 1)
    jumps = int((same & cut).sum())
    seg = np.concatenate([[1], 1 + np.cumsum(cut)]).astype(np.float64)
    if jumps:
        # Old id at a frame -> new id: the rows of (old id, frame) are unique.
        lookup = {(int(o), int(f)): n for o, f, n in zip(a[:, 0], a[:, 1], seg)}
        for col in (10, 11):
            a[:, col] = [lookup.get((int(o), int(f)), 0.0) if o > 0 else 0.0 for o, f in zip(a[:, col], a[:, 1])]
    else:
        remap = dict(zip(a[:, 0].astype(int), seg))
        for col in (10, 11):
            a[:, col] = [remap.get(int(o), 0.0) if o > 0 else 0.0 for o in a[:, col]]
    a[:, 0] = seg
    return a, jumps


def ou_paths(counts, sigma, tau, rng):
    """Stationary Ornstein-Uhlenbeck paths (std sigma, correlation time tau s) at 10 Hz, one per
    vehicle, concatenated in row order (rows are sorted by vehicle then frame)."""
    if sigma <= 0:
        return np.zeros(int(counts.sum()))
    a = np.exp(-0.1 / tau)
    n, longest = len(counts), int(counts.max())
    paths = np.empty((n, longest))
    paths[:, 0] = rng.standard_normal(n) * sigma
    step = np.sqrt(1 - a * a) * sigma
    for i in range(1, longest):  # vectorised over vehicles; the loop runs over time
        paths[:, i] = a * paths[:, i - 1] + step * rng.standard_normal(n)
    keep = np.arange(longest)[None, :] < counts[:, None]
    return paths[keep]


def add_observation_effects(a, counts, obs, seed):
    """What SUMO's lane-based model leaves out and NGSIM has (see docs/simulation-calibration.md):
    drivers wander laterally within their lane (SUMO keeps them on the lane centre line), and video
    tracking adds a slowly varying position error in both axes (NGSIM's positions are tracked from
    video and noisy). Both are stationary Ornstein-Uhlenbeck processes per vehicle, seeded."""
    rng = np.random.default_rng(seed)
    lateral = ou_paths(counts, obs["lateral_wander_m"], obs["lateral_wander_tau_s"], rng)
    lateral += ou_paths(counts, obs["tracking_noise_lateral_m"], obs["tracking_noise_tau_s"], rng)
    longitudinal = ou_paths(counts, obs["tracking_noise_longitudinal_m"], obs["tracking_noise_tau_s"], rng)
    a[:, 3] += lateral        # y (lateral; Local_X = -y)
    a[:, 2] += longitudinal   # x (longitudinal)


def convert(args):
    with open(os.path.join(args.site, "site.json")) as f:
        site = json.load(f)
    types = vehicle_types(args.routes)
    x0, x1 = site["observed_x"]
    ids = {}          # SUMO id -> NGSIM id, in order of entry
    cols = []         # one float64 array [n, 15] per time step
    t_start = time.time()
    size = os.path.getsize(args.fcd)
    last_report = 0.0
    with open(args.fcd, "rb") as fh:
        for _, el in ET.iterparse(fh, events=("end",)):
            if el.tag != "timestep":
                continue
            t = float(el.get("time"))
            if t + 1e-6 < args.begin:
                el.clear()
                continue
            frame = int(round((t - args.begin) * 10)) + 1
            rows, leaders = [], []
            for v in el.iter("vehicle"):
                x, y = float(v.get("x")), float(v.get("y"))
                if x < x0 or x > x1:
                    continue
                sid = v.get("id")
                if sid not in ids:
                    ids[sid] = len(ids) + 1
                length, width, cls = types[v.get("type")]
                speed = float(v.get("speed"))
                gap = float(v.get("leaderGap", -1))
                rows.append([ids[sid], frame, x, y, length, width, cls, speed, float(v.get("acceleration", 0.0)),
                             lane_id(v.get("lane"), y, site), gap])
                leaders.append(v.get("leaderID", ""))
            if rows:
                a = np.array(rows, dtype=np.float64)
                # Preceding: the leader SUMO reports, if it is in the section now; Following: the
                # closest vehicle that has this one as its leader.
                row_of = {int(r[0]): i for i, r in enumerate(rows)}
                prec = np.zeros(len(rows))
                foll = np.zeros(len(rows))
                foll_gap = np.full(len(rows), np.inf)
                head = np.zeros(len(rows))
                for i, lid in enumerate(leaders):
                    if not lid or lid not in ids or ids[lid] not in row_of:
                        continue
                    j = row_of[ids[lid]]
                    prec[i] = ids[lid]
                    head[i] = a[i, 10] + a[j, 4]   # front-to-front: gap + leader length
                    if a[i, 10] < foll_gap[j]:
                        foll_gap[j] = a[i, 10]
                        foll[j] = a[i, 0]
                cols.append(np.column_stack([a[:, :10], prec, foll, head]))
            el.clear()
            now = time.time()
            if now - last_report > 2.0:
                last_report = now
                pos = fh.tell()
                print(f"\r{os.path.basename(args.fcd)}: t = {t:.0f} s, {len(ids)} vehicles, {100.0 * pos / size:.0f}%",
                      end="", file=sys.stderr, flush=True)
    if not cols:
        sys.exit(f"{args.fcd}: no vehicle in the observed section after t = {args.begin} s")
    a = np.concatenate(cols)
    order = np.lexsort((a[:, 1], a[:, 0]))
    a = a[order]
    a, jumps = split_at_jumps(a)
    _, inverse, counts = np.unique(a[:, 0], return_inverse=True, return_counts=True)
    if args.observation:
        with open(args.observation) as f:
            obs = json.load(f)["observation"]
        add_observation_effects(a, counts, obs, args.seed)
    speed = a[:, 7]
    headway_ft = a[:, 12] / FT
    time_headway = np.where((a[:, 12] > 0) & (speed > 0.01), a[:, 12] / np.maximum(speed, 0.01), 9999.99)
    out = np.column_stack([
        a[:, 0], a[:, 1], counts[inverse],
        GLOBAL_TIME_ORIGIN_MS + (a[:, 1] - 1) * 100,
        -a[:, 3] / FT, (a[:, 2] - x0) / FT,
        GLOBAL_ORIGIN_FT[0] + a[:, 2] / FT, GLOBAL_ORIGIN_FT[1] - a[:, 3] / FT,
        a[:, 4] / FT, a[:, 5] / FT, a[:, 6], speed / FT, a[:, 8] / FT, a[:, 9],
        a[:, 10], a[:, 11], np.where(a[:, 12] > 0, headway_ft, 0.0), np.where(a[:, 12] > 0, time_headway, 0.0)])
    fmt = ["%d", "%d", "%d", "%d", "%.3f", "%.3f", "%.3f", "%.3f", "%.1f", "%.1f", "%d", "%.2f", "%.2f", "%d",
           "%d", "%d", "%.2f", "%.2f"]
    np.savetxt(args.out, out, fmt=fmt, delimiter=" ")
    print(f"\r{os.path.basename(args.fcd)}: {len(out)} rows, {len(counts)} tracks ({jumps} split at a teleport) "
          f"-> {args.out} "
          f"({time.time() - t_start:.0f} s)", file=sys.stderr)


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--fcd", required=True)
    ap.add_argument("--routes", required=True, help="the route file (vehicle types: length, width, class)")
    ap.add_argument("--site", required=True)
    ap.add_argument("--begin", type=float, default=0.0, help="drop rows before this time (s): warm-up")
    ap.add_argument("--observation", default="", help="drivers.json: add its lateral wander and tracking noise")
    ap.add_argument("--seed", type=int, default=0, help="seed of the observation effects")
    ap.add_argument("--out", required=True)
    convert(ap.parse_args())


if __name__ == "__main__":
    main()
