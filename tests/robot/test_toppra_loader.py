"""TOPP-RA imported through gflab.robot.toppra_loader leaves matplotlib unimported until its plotting is used."""

from __future__ import annotations

import subprocess
import sys

PROBE = """
import sys
from gflab.robot.toppra_loader import toppra
import toppra.algorithm.algorithm as algorithm, toppra.parametrizer as parametrizer
assert "matplotlib" not in sys.modules and "matplotlib.pyplot" not in sys.modules, "matplotlib was imported"
assert hasattr(toppra.algorithm, "TOPPRA") and hasattr(toppra.constraint, "JointVelocityConstraint")
import matplotlib
matplotlib.use("Agg")
figure = parametrizer.plt.figure()  # TOPP-RA's plt: the real pyplot, imported on first use
import matplotlib.pyplot as real
assert type(figure).__name__ == "Figure" and type(real).__name__ == "module" and algorithm.plt.gcf() is real.gcf()
print("ok")
"""


def test_toppra_imports_without_matplotlib_and_plots_with_it():
    r = subprocess.run([sys.executable, "-c", PROBE], capture_output=True, text=True, timeout=120)
    assert r.returncode == 0 and r.stdout.strip() == "ok", r.stderr


def test_an_already_imported_matplotlib_is_left_alone():
    probe = ("import sys, matplotlib.pyplot as plt\nfrom gflab.robot.toppra_loader import toppra\n"
             "import toppra.parametrizer as p\nassert p.plt is plt\nprint('ok')")
    r = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, timeout=120)
    assert r.returncode == 0 and r.stdout.strip() == "ok", r.stderr
