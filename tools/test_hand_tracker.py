#!/usr/bin/env python3
"""Runs the camera sidecar on an image without a hand: the models must load
offline and one empty frame must come out in sinew's schema."""
import json
import os
import subprocess
import sys
import tempfile
import unittest

HERE = os.path.dirname(os.path.abspath(__file__))


class HandTrackerTest(unittest.TestCase):
    def test_image_without_a_hand_gives_an_empty_frame(self):
        import cv2
        import numpy as np

        with tempfile.TemporaryDirectory() as d:
            path = os.path.join(d, "blank.png")
            img = np.full((480, 640, 3), 200, np.uint8)
            cv2.rectangle(img, (100, 100), (300, 250), (40, 90, 160), -1)
            cv2.imwrite(path, img)
            out = subprocess.run(
                [sys.executable, os.path.join(HERE, "hand_tracker.py"), "--image", path, path],
                capture_output=True, text=True, timeout=300,
                env={**os.environ, "CUDA_VISIBLE_DEVICES": ""},
            )
            self.assertEqual(out.returncode, 0, out.stderr)
            lines = [json.loads(l) for l in out.stdout.splitlines() if l.strip()]
            self.assertEqual(len(lines), 2)
            for i, f in enumerate(lines):
                self.assertEqual(f["hands"], [])
                self.assertEqual((f["width"], f["height"]), (640, 480))
                self.assertAlmostEqual(f["t"], i / 30.0)


if __name__ == "__main__":
    unittest.main()
