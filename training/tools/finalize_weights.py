"""Writes the shipped weights: the trainer's EMA export plus the evaluation summary in the
metadata, and a human-readable JSON card beside it.
usage: finalize_weights.py EMA.safetensors EVAL.json [EVAL.json ...] OUT.safetensors
(one equidiff_eval JSON per test set; the summary lists them in order)"""
import json
import os
import sys

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), ".."))
from equidiff import provenance, safetensors_io  # noqa: E402


def summarise(eval_json):
    with open(eval_json) as f:
        ev = json.load(f)
    return {"data": os.path.basename(ev["data"]), "scenes": ev["scenes"], "sampler": ev["sampler"],
               "samples_per_scene": ev["samples_per_scene"],
               "rmse_mean_of_samples_1_5s": [round(x, 3) for x in ev["equidiff"]["mean_of_samples"]["rmse"]],
               "rmse_one_sample_1_5s": [round(x, 3) for x in ev["equidiff"]["one_sample"]["rmse"]],
               "cv_last_displacement_rmse_1_5s": [round(x, 3) for x in ev["cv_last_displacement"]["rmse"]],
               "min_ade": round(ev["equidiff"]["min_ade"], 3), "min_fde": round(ev["equidiff"]["min_fde"], 3),
               "miss_rate": round(ev["equidiff"]["miss_rate"], 4)}


def main(src, eval_jsons, out):
    tensors, meta = safetensors_io.load(src)
    summaries = [summarise(e) for e in eval_jsons]
    meta["evaluation_summary"] = json.dumps(summaries[0] if len(summaries) == 1 else summaries)
    if "training_data" in meta:  # exports of older trainers nest earlier stages as re-encoded text
        meta["training_data"] = json.dumps(provenance.decoded(meta["training_data"]))
    safetensors_io.save(out, tensors, meta)
    card = {k: (json.loads(v) if v[:1] in "{[" else v) for k, v in meta.items()}
    with open(os.path.splitext(out)[0] + ".json", "w") as f:
        json.dump(card, f, indent=1)
    print(f"wrote {out}")


if __name__ == "__main__":
    if len(sys.argv) < 4:
        sys.exit(__doc__)
    main(sys.argv[1], sys.argv[2:-1], sys.argv[-1])
