"""The stiff benchmark's scipy driver runs end to end (it calls the platform's kernels from
Python: a regression of the kernels' Python twins crashes the process, not a test)."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]


def test_bench_stiff_runs_scipy_radau_against_rodas4(tmp_path):
    cmd = [sys.executable, str(REPO / "studies" / "bench_stiff.py"), "--sizes", "10", "--t-end", "0.03",
           "--t-fault", "0.01", "--fault-duration", "0.01", "--scipy", "Radau", "--compiled", "",
           "--no-ref-check", "--no-profile", "--out", str(tmp_path)]
    proc = subprocess.run(cmd, cwd=REPO, capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr[-2000:]
    rows = {r["method"]: r for r in json.loads((tmp_path / "bench_stiff.json").read_text())["rows"]}
    radau, rodas = rows["Radau"], rows["rodas4"]
    assert radau["status"] == "complete" and rodas["status"] == "complete"
    assert radau["t_reached"] >= 0.03 - 1e-12 and radau["steps"] > 10
    # both integrate the same scenario: they agree with the tight-tolerance Rodas4 run
    assert radau["max_diff"] < 0.05 and rodas["max_diff"] < 0.05
