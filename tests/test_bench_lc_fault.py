"""The lc-fault benchmark (studies/bench_lc_fault.py) measures what it says: steps inside the
fault, accuracy against its tight reference, the in-fault and onset modes, and a verdict computed
from them."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]


def test_bench_lc_fault_end_to_end(tmp_path, monkeypatch):
    monkeypatch.syspath_prepend(str(REPO / "studies"))
    import bench_lc_fault

    argv = ["--limiters", "saturation,none,virtual-impedance", "--t-end", "0.26", "--duration", "0.03",
            "--repeats", "1", "--out", str(tmp_path)]
    assert bench_lc_fault.main(argv) == 0
    res = json.loads((tmp_path / "bench_lc_fault.json").read_text())
    rows = {r["limiter"]: r for r in res["rows"]}
    sat, none = rows["saturation"], rows["none"]
    for r in (sat, none):
        assert r["status"] == "complete"
        assert 0 < r["fault_steps"] < r["steps"]
        assert r["error"] < 1e-3  # rtol 1e-5 against the rtol 1e-9 reference, in state scales
        m = r["modes"]
        assert m["max_real"] < m["max_abs_lambda"]
        fast = m["least_damped_fast"]
        assert fast["f_hz"] > 1000.0 and 0.0 < fast["zeta"] < 1.0
        assert len(fast["states"]) == 4
    # the limiter bounds the bridge current: without it the bolted fault drives it far past i_max
    assert sat["peak_i_ratio"] < 2.0 < none["peak_i_ratio"]
    ratio = none["fault_steps"] / sat["fault_steps"]
    assert any(f"{ratio:.1f}x the fault steps of saturation alone" in line for line in res["verdict"])
    # the virtual impedance alone diverges on this fault, and the evidence says why: the faulted
    # system is linearly unstable right after the onset (a fast mode growing by far more than e
    # within the fault), while with saturation nothing grows
    vi = rows["virtual-impedance"]
    assert vi["status"] == "failed" and "diverged" in vi["message"]
    grow = vi["onset_modes"]
    assert grow["max_real"] * 0.03 > 10.0 and grow["max_real_f_hz"] > 1000.0
    assert any(line.startswith("virtual-impedance: linearly unstable") for line in res["verdict"])
    assert sat["onset_modes"]["max_real"] * 0.03 < 1.0
    assert not any(line.startswith("saturation: linearly unstable") for line in res["verdict"])
    assert np.isfinite(sat["wall_s"]) and (tmp_path / "bench_lc_fault.md").exists()
    sys.modules.pop("bench_lc_fault", None)
