"""scripts/render_frames.py: writes the three pictures, small, at the asked size."""

import subprocess
import sys
from pathlib import Path

import numpy as np
from PIL import Image

SCRIPT = Path(__file__).resolve().parents[2] / "scripts" / "render_frames.py"


def test_render_frames_writes_the_pictures(tmp_path):
    result = subprocess.run(
        [sys.executable, str(SCRIPT), "--out", str(tmp_path), "--height", "96", "--width", "128", "--progress", "0.2"],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert result.returncode == 0, result.stderr
    pictures = (("render_line_tracking.png", 128), ("render_random_line.png", 128), ("robots.png", 255),
                ("obstacle_line.png", 256))  # fmt: skip
    for name, width in pictures:
        image = np.asarray(Image.open(tmp_path / name).convert("RGB"))
        assert image.shape == (96, width, 3) and image.std() > 5
        assert name in result.stdout
    robots = np.asarray(Image.open(tmp_path / "robots.png").convert("L"), dtype=float)
    panels = np.split(robots[:, :255], 3, axis=1)  # one robot each: no two panels alike
    assert min(np.abs(a - b).mean() for a, b in ((panels[0], panels[1]), (panels[1], panels[2]))) > 1.0
