"""The evaluator end to end (eval/tools/equidiff_eval.cc) on the real US-101 subset and the shipped weights:
the per-scene file (--scenes_json) agrees with the summary it was reduced to, and the along/cross-track
calibration does not depend on the map frame (--rotate turns every scene and its noise).

Run by ctest with EQUIDIFF_BUILD_DATASET, EQUIDIFF_EVAL, EQUIDIFF_WEIGHTS and EQUIDIFF_NGSIM_SUBSET set."""
import json
import math
import os
import subprocess
import sys
import tempfile
import unittest

SCENES = 12


def run_eval(directory, data, name, *extra):
    summary, scenes = os.path.join(directory, f"{name}.json"), os.path.join(directory, f"{name}_scenes.json")
    subprocess.run([os.environ["EQUIDIFF_EVAL"], "--weights", os.environ["EQUIDIFF_WEIGHTS"], "--data", data,
                    "--max_scenes", str(SCENES), "--samples", "6", "--sampler", "ddim", "--ddim_steps", "4",
                    "--threads", "1", "--bootstrap", "50", "--json", summary, "--scenes_json", scenes, *extra],
                   check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    with open(summary) as f, open(scenes) as g:
        return json.load(f), json.load(g)


class EvalToolTest(unittest.TestCase):
    @classmethod
    def setUpClass(cls):
        cls.tmp = tempfile.TemporaryDirectory()
        subprocess.run([os.environ["EQUIDIFF_BUILD_DATASET"], "--out", cls.tmp.name, "--name", "t", "--split", "test",
                        "--sample_stride", "50", os.environ["EQUIDIFF_NGSIM_SUBSET"]],
                       check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        data = os.path.join(cls.tmp.name, "t-test.safetensors")
        cls.summary, cls.scenes = run_eval(cls.tmp.name, data, "plain")
        cls.rotated_summary, cls.rotated_scenes = run_eval(cls.tmp.name, data, "rotated", "--rotate")

    @classmethod
    def tearDownClass(cls):
        cls.tmp.cleanup()

    def test_every_scene_is_written_once_in_dataset_order(self):
        self.assertEqual(len(self.scenes), SCENES)
        indices = [s["index"] for s in self.scenes]
        self.assertEqual(indices, sorted(set(indices)))
        self.assertEqual(len({s["vehicle"] for s in self.scenes}), self.summary["protocol"]["vehicles"])

    def test_the_summary_is_the_reduction_of_the_scenes(self):
        p = self.summary["protocol"]
        for h in range(5):
            rmse = math.sqrt(sum(s["model_sq"][h] for s in self.scenes) / SCENES)
            self.assertAlmostEqual(rmse, p["averaging"]["rmse_mean_of_samples"][h], places=9)
            cv = math.sqrt(sum(s["cv_sq"][h] for s in self.scenes) / SCENES)
            self.assertAlmostEqual(rmse / cv, p["rmse_ratio_to_cv"][h][0], places=9)
            for key in ("nll_along", "nll_cross"):
                mean = sum(s[key][h] for s in self.scenes) / SCENES
                self.assertAlmostEqual(mean, p["calibration"][key]["mean"][h], places=9)
                median = sorted(s[key][h] for s in self.scenes)[SCENES // 2]
                self.assertAlmostEqual(median, p["calibration"][key]["median"][h], places=9)
            for side in ("along", "cross"):
                share = sum(s[f"outside_{side}"][h] for s in self.scenes) / SCENES
                self.assertAlmostEqual(share, p["calibration"][f"outside_range_{side}"][h], places=12)
            # Along and across split the squared error exactly.
            for s in self.scenes:
                self.assertAlmostEqual(s["model_along_sq"][h] + s["model_cross_sq"][h], s["model_sq"][h], places=9)
        self.assertAlmostEqual(p["calibration"]["outside_range_if_calibrated"], 2 / 7, places=12)
        still = sum(s["standing_still"] for s in self.scenes) / SCENES
        self.assertAlmostEqual(p["calibration"]["standing_still_share"], still, places=12)

    def test_calibration_in_the_heading_frame_does_not_depend_on_the_map_frame(self):
        # The engine runs in float32 on world coordinates of hundreds of metres, so positions move by
        # ~1e-5 m under rotation; an NLL over a kernel of 0.1 m width moves by ~1e-3 nats. A frame
        # bug (along and across mixed up, or the heading not turned) moves them by nats.
        # A target that has not moved in its last step has no heading: its frame is the map's (the
        # documented fallback), which does not turn, so only moving targets are compared.
        moving = [(a, b) for a, b in zip(self.scenes, self.rotated_scenes) if not a["standing_still"]]
        self.assertGreaterEqual(len(moving), SCENES // 2)
        for plain, turned in moving:
            self.assertFalse(turned["standing_still"])
            for key, tolerance in (("nll_along", 0.02), ("nll_cross", 0.02), ("model_along_sq", 1e-3),
                                   ("model_cross_sq", 1e-3)):
                for a, b in zip(plain[key], turned[key]):
                    self.assertLess(abs(a - b), tolerance * max(1.0, abs(a)), f"{key} scene {plain['index']}")
            self.assertEqual(plain["outside_along"], turned["outside_along"])


if __name__ == "__main__":
    sys.exit(unittest.main())
