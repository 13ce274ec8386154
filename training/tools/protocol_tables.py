"""Writes docs/results/protocol.md from the evaluator's JSON files in docs/results/protocol/: the lever table
(every lever run's validation-selected weights on the validation and test parts of both real files) and the
shipped model's tables. Validation columns are what selection used; test columns are reported, never selected on.
usage: protocol_tables.py [RESULTS_DIR] [OUT.md]"""
import glob
import json
import os
import sys

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
from tools.select_model import score   # noqa: E402

SETS = (("us101t", "US-101"), ("i80t", "I-80"))


def load(path):
    with open(path) as f:
        return json.load(f)


def ratio_cell(ev, h=4, interval=True):
    r = ev["protocol"]["rmse_ratio_to_cv"][h]
    return f"{r[0]:.3f} [{r[1]:.3f}, {r[2]:.3f}]" if interval else f"{r[0]:.3f}"


# Runs that are not lever configs but are compared on the same validation and test parts.
EXTRA_RUNS = (("previous_shipped", "the weights shipped before this protocol (US-101 by vehicle id over all 15 minutes, "
                                   "and simulated traffic; never saw I-80)"),
              ("finetune_i80_c128", "C = 128: the previous weights fine-tuned on both train parts with every lever of "
                                    "lever 5 (training/configs/protocol/finetune_i80_c128.json)"),
              ("scratch_c128", "C = 128 from scratch on both train parts with every lever of lever 5, 8,500 steps, "
                               "validation-selected (training/configs/protocol/ship_c128.json, stopped at step 8,500): "
                               "never saw any test minute of either file"),
              ("scratch_c128_continue", "scratch_c128 trained 3,500 steps further (12,000 in all; "
                                        "training/configs/protocol/scratch_c128_continue.json, AdamW restarted), "
                                        "validation-selected: never saw any test minute of either file"),
              ("scratch_c128_continue2", "scratch_c128_continue trained 3,000 steps further (15,000 in all; "
                                         "training/configs/protocol/scratch_c128_continue2.json, AdamW restarted), "
                                         "validation-selected: never saw any test minute of either file"),
              ("scratch_c128_continue3", "scratch_c128_continue2 trained 4,000 steps further at half the learning rate "
                                         "(19,000 in all; training/configs/protocol/scratch_c128_continue3.json, stopped "
                                         "at step 4,000 of 6,000, AdamW restarted), validation-selected: never saw any "
                                         "test minute of either file"),
              ("scratch_c128_continue4", "scratch_c128_continue3 trained 6,000 steps further at the same learning rate "
                                         "(25,000 in all; training/configs/protocol/scratch_c128_continue4.json, AdamW "
                                         "restarted), validation-selected: never saw any test minute of either file"),
              ("scratch_c128_continue5", "scratch_c128_continue4 trained 6,000 steps further at half its learning rate "
                                         "(31,000 in all; training/configs/protocol/scratch_c128_continue5.json, AdamW "
                                         "restarted), validation-selected: never saw any test minute of either file"),
              ("scratch_c128_nonoise", "scratch_c128_continue5 without history noise: the same start (25,000 steps), "
                                       "rate, seed, data and 6,000 steps (training/configs/protocol/"
                                       "scratch_c128_nonoise.json), validation-selected: never saw any test minute of "
                                       "either file"),
              ("scratch_c128_nonoise_continue", "scratch_c128_nonoise trained 6,000 steps further at the same rate, "
                                                "without history noise (best at 5,500: 36,500 in all; "
                                                "training/configs/protocol/scratch_c128_nonoise_continue.json, AdamW "
                                                "restarted), validation-selected: never saw any test minute of either "
                                                "file"),
              ("scratch_c128_nonoise_continue2", "scratch_c128_nonoise_continue trained 6,000 steps further at the "
                                                 "same rate, without history noise (training/configs/protocol/"
                                                 "scratch_c128_nonoise_continue2.json, AdamW restarted), "
                                                 "validation-selected: never saw any test minute of either file"),
              ("scratch_c128_nonoise_lowlr", "scratch_c128_nonoise_continue trained 6,000 steps further at 2e-5 "
                                             "instead of 5e-5, without history noise (training/configs/protocol/"
                                             "scratch_c128_nonoise_lowlr.json, AdamW restarted), validation-selected: "
                                             "never saw any test minute of either file"),
              ("scratch_c128_nonoise_continue3", "scratch_c128_nonoise_continue2 (shipped 2026-12-22) trained 6,000 "
                                                 "steps further at the same rate, without history noise "
                                                 "(training/configs/protocol/scratch_c128_nonoise_continue3.json, "
                                                 "AdamW restarted), validation-selected: never saw any test minute of "
                                                 "either file"),
              ("scratch_c128_nonoise_us101mix", "scratch_c128_nonoise_continue3 trained 6,000 steps further at the same "
                                                "rate, without history noise, three batches in four from US-101 instead "
                                                "of one in two (training/configs/protocol/scratch_c128_nonoise_us101mix."
                                                "json, AdamW restarted), validation-selected: never saw any test minute "
                                                "of either file"),
              ("scratch_c128_nonoise_sim", "scratch_c128_nonoise_continue3 trained 6,000 steps further at the same rate, "
                                           "without history noise, one batch in five from the simulated train runs "
                                           "(training/configs/protocol/scratch_c128_nonoise_sim.json, AdamW restarted), "
                                           "validation-selected: never saw any test minute of either real file"),
              ("scratch_c128_nonoise_i80lateral", "scratch_c128_nonoise_continue3 trained 6,000 steps further at the "
                                                  "same rate, without history noise, the cross-track part of the noise "
                                                  "error of I-80 batches left out of the loss (lane-centre lateral "
                                                  "positions; training/configs/protocol/scratch_c128_nonoise_i80lateral."
                                                  "json, AdamW restarted), validation-selected: never saw any test "
                                                  "minute of either file"),
              ("scratch_c128_nonoise_i80lateral2", "scratch_c128_nonoise_i80lateral (shipped 2026-12-22) trained 6,000 "
                                                   "steps further the same way (training/configs/protocol/"
                                                   "scratch_c128_nonoise_i80lateral2.json, AdamW restarted), "
                                                   "validation-selected: never saw any test minute of either file"),
              ("scratch_c128_nonoise_i80lateral3", "scratch_c128_nonoise_i80lateral2 trained 6,000 steps further the "
                                                   "same way (training/configs/protocol/"
                                                   "scratch_c128_nonoise_i80lateral3.json, AdamW restarted), "
                                                   "validation-selected: never saw any test minute of either file"),
              ("scratch_c128_nonoise_i80lateral4", "scratch_c128_nonoise_i80lateral3 (shipped 2026-12-22 until run 16) trained 6,000 "
                                                   "steps further the same way (training/configs/protocol/"
                                                   "scratch_c128_nonoise_i80lateral4.json, AdamW restarted), "
                                                   "validation-selected; not shipped (bf16 outlier row, evaluation.md)"),
              ("scratch_c128_nonoise_i80lateral5", "scratch_c128_nonoise_i80lateral4 trained 6,000 steps further the "
                                                   "same way (training/configs/protocol/"
                                                   "scratch_c128_nonoise_i80lateral5.json, AdamW restarted), "
                                                   "validation-selected: never saw any test minute of either file"),
              ("scratch_c128_nonoise_i80lateral6", "scratch_c128_nonoise_i80lateral5 trained 12,000 steps further "
                                                   "the same way (training/configs/protocol/"
                                                   "scratch_c128_nonoise_i80lateral6.json, AdamW restarted), "
                                                   "validation-selected: never saw any test minute of either file"),
              ("scratch_c128_nonoise_i80lateral7", "scratch_c128_nonoise_i80lateral6 trained further the same way "
                                                   "(training/configs/protocol/scratch_c128_nonoise_i80lateral7.json, "
                                                   "stopped at step 4,000 of 9,000, best at 500; AdamW restarted), "
                                                   "validation-selected: never saw any test minute of either file"),
              ("scratch_c128_nonoise_early", "scratch_c128_nonoise_i80lateral5 trained 6,000 steps further with the "
                                             "first 2 s of the future weighted 4 to 1 in the loss (early_loss_weight "
                                             "[10, 4]; training/configs/protocol/scratch_c128_nonoise_early.json, the "
                                             "seed and batches of scratch_c128_nonoise_i80lateral6), validation-"
                                             "selected: never saw any test minute of either file"),
              ("scratch_c128_nonoise_anneal", "scratch_c128_nonoise_i80lateral7 trained 6,000 steps further with the "
                                              "rate decayed from 5e-5 to 1e-6 on a half cosine (lr_final; training/"
                                              "configs/protocol/scratch_c128_nonoise_anneal.json, best at 4,000; AdamW "
                                              "restarted), validation-selected: never saw any test minute of either file"),
              ("scratch_c128_nonoise_ema", "scratch_c128_nonoise_i80lateral7 trained 6,000 steps further at its constant "
                                           "rate with the EMA decay 0.9998 instead of 0.999 (training/configs/protocol/"
                                           "scratch_c128_nonoise_ema.json; AdamW restarted), validation-selected: never "
                                           "saw any test minute of either file"),
              ("scratch_c128_nonoise_anneal2", "scratch_c128_nonoise_anneal trained 6,000 steps further with the rate "
                                               "decayed from 2.5e-5 to 1e-6 on a half cosine (training/configs/protocol/"
                                               "scratch_c128_nonoise_anneal2.json; AdamW restarted), validation-selected: "
                                               "never saw any test minute of either file"),
              ("scratch_c128_nonoise_anneal_long", "scratch_c128_nonoise_i80lateral7 trained 12,000 steps further with "
                                                   "the rate decayed from 5e-5 to 1e-6 on a half cosine (training/configs/"
                                                   "protocol/scratch_c128_nonoise_anneal_long.json, best at 11,000; AdamW "
                                                   "restarted), validation-selected: never saw any test minute of either "
                                                   "file"),
              ("scratch_c128_nonoise_anneal_xlong", "scratch_c128_nonoise_i80lateral7 trained further with the rate "
                                                    "decayed from 5e-5 to 1e-6 over 18,000 steps on a half cosine "
                                                    "(training/configs/protocol/scratch_c128_nonoise_anneal_xlong.json, "
                                                    "stopped at 15,500, best there; AdamW restarted), validation-selected: "
                                                    "never saw any test minute of either file"),
              ("soup_12_13", "checkpoint averaging: the element-wise mean of the weights of scratch_c128_nonoise_i80lateral "
                             "and scratch_c128_nonoise_i80lateral2 (training/tools/average_weights.py), no training"),
              ("soup_10_11_12", "checkpoint averaging of the three levers started from scratch_c128_nonoise_continue3: "
                                "scratch_c128_nonoise_us101mix, scratch_c128_nonoise_sim and "
                                "scratch_c128_nonoise_i80lateral (a uniform soup), no training"),
              ("soup_10_12_13", "checkpoint averaging of scratch_c128_nonoise_us101mix, scratch_c128_nonoise_i80lateral "
                                "and scratch_c128_nonoise_i80lateral2, no training"),
              ("soup_19_20", "checkpoint averaging of the two anneals of scratch_c128_nonoise_i80lateral7: "
                             "scratch_c128_nonoise_anneal (6,000 steps) and scratch_c128_nonoise_anneal_long (12,000), "
                             "no training"),
              ("soup_11_12_13", "checkpoint averaging of scratch_c128_nonoise_sim, scratch_c128_nonoise_i80lateral and "
                                "scratch_c128_nonoise_i80lateral2, no training"))


def lever_rows(results, sampler):
    rows = []
    configs = sorted(glob.glob("training/configs/protocol/lever*.json"), key=lambda p: int(os.path.basename(p)[5:].split("_")[0]))
    runs = [(os.path.basename(c)[:-5], load(c)["comment"].split(": ", 1)[1].split(". Same seed")[0]) for c in configs]
    for name, comment in runs + list(EXTRA_RUNS):
        files = {(s, part): os.path.join(results, f"{name}_{s}-{part}_{sampler}.json") for s, _ in SETS for part in ("val", "test")}
        if not all(os.path.exists(p) for p in files.values()):
            continue
        ev = {k: load(p) for k, p in files.items()}
        val_mean = score({s: ev[(s, "val")] for s, _ in SETS})   # the selection rule's score
        rows.append(f"| {name} | {comment} | {val_mean:.3f} | " +
                    " | ".join(ratio_cell(ev[(s, 'val')], interval=False) for s, _ in SETS) + " | " +
                    " | ".join(ratio_cell(ev[(s, 'test')]) for s, _ in SETS) + " |")
    return rows


def shipped_table(results, prefix, sampler):
    out = []
    for s, label in SETS:
        path = os.path.join(results, f"{prefix}_{s}-test_{sampler}.json")
        if not os.path.exists(path):
            continue
        ev = load(path)
        p = ev["protocol"]
        m, cv = ev["equidiff"]["mean_of_samples"]["rmse"], ev["cv_last_displacement"]["rmse"]
        out.append(f"\n**{label} test part** ({ev['scenes']} scenes, {p['vehicles']} vehicles, {ev['sampler']}, "
                   f"{ev['samples_per_scene']} samples; rotated: {ev['rotated']})\n")
        out.append("| | 1 s | 2 s | 3 s | 4 s | 5 s |\n| --- | --- | --- | --- | --- | --- |")
        out.append("| CV (last 0.2 s) | " + " | ".join(f"{x:.2f}" for x in cv) + " |")
        out.append(f"| EquiDiff, mean of {ev['samples_per_scene']} | " + " | ".join(f"{x:.2f}" for x in m) + " |")
        out.append("| ratio to CV [95 % interval, vehicles resampled] | " +
                   " | ".join(f"{r[0]:.3f} [{r[1]:.3f}, {r[2]:.3f}]" for r in p["rmse_ratio_to_cv"]) + " |")
        hf = p["heading_frame"]
        for key, name in (("model_along", "EquiDiff along heading"), ("cv_along", "CV along heading"),
                          ("model_cross", "EquiDiff across heading"), ("cv_cross", "CV across heading")):
            out.append(f"| {name} | " + " | ".join(f"{x:.2f}" for x in hf[key]) + " |")
        av = p["averaging"]
        out.append("| EquiDiff model mean (N → ∞, estimated) | " + " | ".join(f"{x:.2f}" for x in av["rmse_model_mean_estimate"]) + " |")
        out.append("| RMS averaging term √(tr Σ / N) | " + " | ".join(f"{x:.2f}" for x in av["rms_averaging_term"]) + " |")
        cal = p.get("calibration")
        if cal:   # results written before the evaluator split the NLL have none
            for side in ("along", "cross"):
                out.append(f"| NLL {side} heading, mean / median | " + " | ".join(
                    f"{m:.2f} / {d:.2f}" for m, d in zip(cal[f"nll_{side}"]["mean"], cal[f"nll_{side}"]["median"])) + " |")
                out.append(f"| truth outside the samples, {side} (calibrated: {cal['outside_range_if_calibrated']:.3f}) | " +
                           " | ".join(f"{x:.3f}" for x in cal[f"outside_range_{side}"]) + " |")
        e = ev["equidiff"]
        out.append(f"\nminADE {e['min_ade']:.2f}, minFDE {e['min_fde']:.2f}, miss rate {e['miss_rate']:.3f}, "
                   f"NLL at 1..5 s " + " ".join(f"{x:.2f}" for x in e["nll"]))
    return out


def main():
    results = sys.argv[1] if len(sys.argv) > 1 else "docs/results/protocol"
    out_md = sys.argv[2] if len(sys.argv) > 2 else "docs/results/protocol.md"
    lines = ["# Results under the time-split protocol", "",
             "Generated by `training/tools/protocol_tables.py` from the evaluator's JSON files in "
             "`docs/results/protocol/`; the protocol is described in [evaluation.md](../evaluation.md).", "",
             "## Lever table", "",
             "C = D = 64, 1,500 steps, the same seed; each run's weights are the checkpoint with the lowest mean "
             "validation ratio to CV (every 500 steps). DDIM-20, 20 samples, 1000 scenes (all of I-80's validation "
             "part: 798). Ratio = RMSE of the mean of 20 / RMSE of CV (last 0.2 s). *Selection uses the validation "
             "columns only*; test columns are 5 s ratios with 95 % intervals from resampling vehicles.", "",
             "| run | what | mean val ratio (1–5 s, both files) | val US-101 5 s | val I-80 5 s | test US-101 5 s | test I-80 5 s |",
             "| --- | --- | --- | --- | --- | --- | --- |"]
    lines += lever_rows(results, "ddim20")
    for prefix, title in (("shipped", "Shipped model"), ("shipped_rotated", "Shipped model, every scene rotated")):
        for sampler in ("ddpm", "ddim20"):
            t = shipped_table(results, prefix, sampler)
            if t:
                lines += ["", f"## {title}, {sampler}"] + t
    with open(out_md, "w") as f:
        f.write("\n".join(lines) + "\n")
    print(out_md)


if __name__ == "__main__":
    main()
