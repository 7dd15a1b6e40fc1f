"""scripts/render_frames.py: writes both pictures, small, at the asked size."""

import subprocess
import sys
from pathlib import Path

import numpy as np
from PIL import Image

SCRIPT = Path(__file__).resolve().parents[2] / "scripts" / "render_frames.py"


def test_render_frames_writes_both_pictures(tmp_path):
    result = subprocess.run(
        [sys.executable, str(SCRIPT), "--out", str(tmp_path), "--height", "96", "--width", "128", "--progress", "0.2"],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert result.returncode == 0, result.stderr
    for name in ("render_line_tracking.png", "render_random_line.png"):
        image = np.asarray(Image.open(tmp_path / name).convert("RGB"))
        assert image.shape == (96, 128, 3) and image.std() > 5
        assert name in result.stdout
