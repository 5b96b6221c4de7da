"""The "Your own system in 20 lines" script of the docs runs and says what the page says.

The TORA with the rotor angle as output: relative degree 2 and the zero dynamics of
the cart on its spring, ẍ = −k x / (M + m), poles ±i √(k / (M + m)) (derived by hand:
with θ ≡ const the first equation of motion is (M + m) ẍ + k x = 0).
"""

import os
import re
import subprocess
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
SCRIPT = ROOT / "docs" / "engine" / "own_system.py"


def test_own_system_script_is_short_and_right():
    code = [line for line in SCRIPT.read_text().splitlines()
            if line.strip() and not line.lstrip().startswith("#")]
    assert len(code) <= 20, len(code)
    env = dict(os.environ, MPLBACKEND="module://recording_backend",
               PYTHONPATH=os.pathsep.join(filter(None, [str(ROOT), str(ROOT / "tests"),
                                                        os.environ.get("PYTHONPATH")])))
    out = subprocess.run([sys.executable, str(SCRIPT)], capture_output=True, text=True,
                         env=env, check=True, cwd=ROOT).stdout
    assert re.search(r"shown: 1 figure\(s\), [3-9] axes", out), out   # it shows its figure
    assert "relative degree (2,) at this point" in out
    assert "-k*x/(M + m)" in out
    w = float(re.search(r"\[0\.-(\d+\.\d+)j", out).group(1))
    assert np.isclose(w, np.sqrt(190.0 / 1.5), rtol=1e-8)
    assert "FTLE +0.000 1/s" in out
