"""Stores a spread calibration (scripts/fit_calibration.py's JSON) in a weights file's metadata as
'calibration' (docs/calibration.md), leaving every tensor byte for byte as it was, and rewrites the
human-readable JSON card beside it. 'none' as CAL.json removes it.
usage: set_calibration.py WEIGHTS.safetensors CAL.json|none"""
import json
import os
import sys

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), ".."))
from equidiff import safetensors_io  # noqa: E402


def main(path, cal_path):
    tensors, meta = safetensors_io.load(path)
    if cal_path == "none":
        meta.pop("calibration", None)
    else:
        with open(cal_path) as f:
            cal = json.load(f)
        meta["calibration"] = json.dumps(cal, separators=(",", ":"))
    safetensors_io.save(path + ".tmp", tensors, meta)
    after, _ = safetensors_io.load(path + ".tmp")
    assert sorted(after) == sorted(tensors) and all(after[k].numpy().tobytes() == tensors[k].numpy().tobytes()
                                                    for k in tensors), "tensors changed"
    os.replace(path + ".tmp", path)
    card_path = os.path.splitext(path)[0] + ".json"
    if os.path.exists(card_path):
        with open(card_path) as f:
            card = json.load(f)
        if cal_path == "none":
            card.pop("calibration", None)
        else:
            card["calibration"] = cal
        with open(card_path, "w") as f:
            json.dump(card, f, indent=1)
    print(f"wrote {path}")


if __name__ == "__main__":
    if len(sys.argv) != 3:
        sys.exit(__doc__)
    main(sys.argv[1], sys.argv[2])
