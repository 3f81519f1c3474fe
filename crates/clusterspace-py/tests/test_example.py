"""The README's Python example: it is the file examples/iv_b_theta_c.py, and it runs IV.B,
turns theta_c through the paper's 30 degrees and back, and plots it."""

import pathlib
import subprocess
import sys

import pytest

ROOT = pathlib.Path(__file__).resolve().parents[3]
EXAMPLE = ROOT / "crates" / "clusterspace-py" / "examples" / "iv_b_theta_c.py"


def test_the_readme_shows_the_example_file_whole():
    readme = (ROOT / "README.md").read_text()
    assert EXAMPLE.read_text().strip() in readme


def test_the_example_runs_iv_b_and_plots_theta_c(tmp_path):
    out = tmp_path / "theta_c.png"
    done = subprocess.run(
        [sys.executable, str(EXAMPLE), str(out)],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=600,
    )
    peak = float(done.stdout.split("peaked at ")[1].split(" deg")[0])
    assert peak <= -30.0, done.stdout
    assert "collisions: 0" in done.stdout
    try:
        import matplotlib  # noqa: F401
    except ImportError:
        assert "pip install matplotlib" in done.stderr
        pytest.skip("matplotlib is not installed: the plot is not drawn")
    assert done.returncode == 0, done.stderr
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
