"""``inspect --png``: a picture of a recorded mission, drawn from the recording alone."""

import subprocess
import sys
from pathlib import Path

import matplotlib.image as mpimg
import numpy as np

ROOT = Path(__file__).resolve().parents[2]


def test_png_of_a_fastsim_recording(tmp_path):
    rrd, png = tmp_path / "m.rrd", tmp_path / "m.png"
    cli = [sys.executable, "-c", "import sys; from swarm_mission.gcs.cli import main; sys.exit(main(sys.argv[1:]))"]
    subprocess.run(cli + ["fastsim", "configs/case1.toml", "--set", "mission.robots=3", "--rrd", str(rrd)],
                   check=True, cwd=ROOT, capture_output=True, timeout=120)
    proc = subprocess.run(cli + ["inspect", str(rrd), "--png", str(png)], cwd=ROOT, capture_output=True,
                          text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    image = mpimg.imread(png)
    assert image.shape[0] > 300 and image.shape[1] > 300
    assert np.std(image[..., :3]) > 0.05  # a drawing, not a blank canvas
