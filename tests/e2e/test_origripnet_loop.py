"""The loop closed on OriGripNet's estimate, and the shipped weights against their recorded metrics."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from app.force.shipped import quick_check
from app.run.inspect_rrd import read_recording
from tests.conftest import HANG_GUARD_S


def test_shipped_weights_match_their_recorded_metrics() -> None:
    report = quick_check()
    assert report["ok"], "\n".join(report["lines"])
    for row in report["measured"].values():
        assert row["frames"] > 500


@pytest.mark.slow  # CI's slow step runs it (the default run stays under 6 minutes)
def test_run_on_the_estimate(tmp_path: Path) -> None:
    rec = tmp_path / "origripnet.rrd"
    proc = subprocess.run([sys.executable, "-m", "app.cli", "run", "--force-source", "origripnet", "--json",
                           "--record", str(rec)], capture_output=True, text=True, timeout=HANG_GUARD_S)
    result = json.loads(proc.stdout)
    assert result["outcome"] == "success", result["reason"]
    assert not result["broken"] and result["peak_force_true_n"] <= result["force_limit_n"]
    data = read_recording(rec)
    true = {t: v[0] for t, v in data["force/true"] if v}
    estimate = {t: v[0] for t, v in data["force/estimate"] if v and t in true}
    gripped = [t for t, v in true.items() if v > 0.5]
    assert len(gripped) > 60  # it held the object for more than a second
    error = np.mean([abs(estimate[t] - true[t]) for t in gripped])
    assert error < 0.5, f"estimate off the load cell by {error:.2f} N on average while gripped"
    assert "cameras/wrist/rgb/joints" in data  # the joints the network found, over the wrist image


def test_onnx_runtime_gives_what_the_checked_weights_give() -> None:
    """The loop runs the shipped ONNX graph; it must estimate what the torch weights on record do."""
    from perception.force.origripnet import WEIGHTS_DIR, load_shipped

    eager = load_shipped("origami3", runtime="torch")
    onnx = load_shipped("origami3")
    with np.load(WEIGHTS_DIR / "quick_set.npz") as q:
        rgb, pressure = q["origami3__rgb"][::40], q["origami3__pressure_pa"][::40]
    for image, p in zip(rgb, pressure):
        (fa, ja, sa), (fb, jb, sb) = eager.estimate(image, float(p)), onnx.estimate(image, float(p))
        assert abs(fa - fb) < 1e-3 and np.abs(ja - jb).max() < 1e-4 and np.abs(sa - sb).max() < 1e-4


def test_a_run_starts_without_torch_scipy_or_filterpy() -> None:
    """The command line imports none of them, nor rerun (the loop's import: `gripcell --help` took 2.5 to 3 s with
    them, 0.5 to 0.8 s without), and the loop with OriGripNet's shipped graph in ONNX Runtime imports none of the
    three (torch and an export at each run were 3.4 s of a fragile run's start, filterpy's scipy 1.5 s)."""
    heavy = "[k for k in ('torch', 'scipy', 'filterpy', 'rerun') if k in sys.modules]"
    code = (f"import sys, numpy as np; import app.cli; app.cli.build(); print({heavy}); import app.run.loop; "
            "from perception.force.origripnet import OriGripNetSource; "
            "m = OriGripNetSource('origami3').model; f, j, s = m.estimate(np.zeros((128, 128, 3), np.uint8), 2e4); "
            f"print(bool(np.isfinite(f)) and j.ndim == 2 and j.shape[1] == 2, {heavy})")
    root = Path(__file__).resolve().parents[2]
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=root, check=True,
                         timeout=HANG_GUARD_S).stdout.strip().splitlines()
    assert out == ["[]", "True ['rerun']"], out
