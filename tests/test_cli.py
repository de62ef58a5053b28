"""Command line: --help, exit codes, run/show/plot round trip."""

from __future__ import annotations

import subprocess
import sys

import h5py
import numpy as np
import pytest

from gridforming.cli import main


@pytest.mark.parametrize("cmd", [[], ["run"], ["show"], ["plot"], ["cases"], ["demo"]])
def test_help_everywhere(cmd, capsys):
    with pytest.raises(SystemExit) as ei:
        main([*cmd, "--help"])
    assert ei.value.code == 0
    assert "usage" in capsys.readouterr().out


def test_run_show_plot(tmp_path, capsys):
    out = tmp_path / "runs.h5"
    code = main(["run", "paper-smib", "--controller", "ph-lvoc", "--param", "alpha_kVMW=0.04",
                 "--event", "setpoint@0.5:converter=vsc,p_mw=2.5,q_mvar=0", "--t-end", "1.0",
                 "--out", str(out), "--run-id", "r1", "--quiet"])
    assert code == 0
    text = capsys.readouterr().out
    assert "saved run r1" in text
    assert main(["show", str(out), "--run-id", "r1"]) == 0
    assert "r1" in capsys.readouterr().out
    assert main(["plot", str(out), "--out-dir", str(tmp_path / "figs")]) == 0
    pngs = sorted((tmp_path / "figs").glob("*.png"))
    assert len(pngs) == 2 and all(p.stat().st_size > 10_000 for p in pngs)


def test_exit_codes(tmp_path, capsys):
    out = tmp_path / "x.h5"
    assert main(["run", "paper-smib", "--param", "alpah=1", "--t-end", "1", "--out", str(out)]) == 2
    assert 'unknown parameter "alpah"' in capsys.readouterr().err
    assert main(["run", "paper-smib", "--event", "phase@5:deg=10", "--t-end", "1",
                 "--out", str(out)]) == 2
    with h5py.File(tmp_path / "foreign.h5", "w") as h:
        h["a"] = 1
    assert main(["show", str(tmp_path / "foreign.h5")]) == 3
    assert main(["run", "paper-smib", "--t-end", "1", "--out", str(out), "--solver", "dopri5",
                 "--rtol", "0"]) == 2
    with pytest.raises(SystemExit) as ei:  # argparse usage error
        main(["run", "paper-smib", "--out", str(out)])
    assert ei.value.code == 2


def test_console_script_installed():
    r = subprocess.run([sys.executable, "-m", "gridforming.cli", "cases"], capture_output=True,
                       text=True, timeout=120)
    assert r.returncode == 0 and "paper-smib" in r.stdout


def test_run_lc_fault_reports_overcurrent(tmp_path, capsys):
    """--fidelity lc with inner parameters: a deep sag pushes the bridge current of paper-smib's
    converter to about 1.0 pu; with i_max = 0.8 the summary names the overcurrent.  With the
    saturation limiter the current is held near i_max (it overshoots by about 12 % for a
    millisecond, the current loop's response: README, current limiting)."""
    from gridforming.store import open_run

    out = tmp_path / "lc.h5"
    base = ["run", "paper-smib", "--controller", "dvoc", "--fidelity", "lc", "--solver", "rodas4",
            "--rtol", "1e-5", "--atol", "1e-7", "--event", "sag@0.1:depth=0.9,duration=0.05",
            "--t-end", "0.3", "--out", str(out), "--quiet", "--param", "i_max=0.8"]
    assert main([*base, "--run-id", "free"]) == 0
    assert "overcurrent (|i_conv| > i_max) at 1 converter(s): vsc" in capsys.readouterr().out
    assert main([*base, "--run-id", "lim", "--param", "limiter=saturation"]) == 0
    free, lim = open_run(out, "free"), open_run(out, "lim")
    r_free = free.signal("i_ratio", "vsc")
    r_lim = lim.signal("i_ratio", "vsc")
    assert r_free.max() > 1.2
    assert r_lim.max() < 1.2 and lim.signal("sat", "vsc").max() > 0
    late = (lim.t > 0.1 + 0.02) & (lim.t < 0.15)  # in the sag, after the current loop transient (~13 ms)
    assert r_lim[late].max() <= 1.0 + 1e-3
    with pytest.raises(SystemExit) as ei:  # argparse: usage error, exit code 2
        main(["run", "paper-smib", "--fidelity", "rlc", "--t-end", "1", "--out", str(out)])
    assert ei.value.code == 2


def test_run_dynamic_network_with_the_w_method_and_jac_reuse(tmp_path, capsys):
    """--solver ros34pw2 and --solver rodas4 --jac-reuse on the dynamic network give the same
    trajectory (two different integrators, rtol 1e-6); --jac-reuse is a rodas4 option only."""
    from gridforming.store import open_run

    out = tmp_path / "dyn.h5"
    base = ["run", "paper-smib", "--controller", "dvoc", "--network", "dynamic", "--rtol", "1e-6",
            "--atol", "1e-8", "--event", "sag@0.1:depth=0.3,duration=0.05", "--t-end", "0.3",
            "--out", str(out), "--quiet"]
    assert main([*base, "--solver", "ros34pw2", "--run-id", "w"]) == 0
    assert main([*base, "--solver", "rodas4", "--jac-reuse", "--run-id", "r"]) == 0
    w, r = open_run(out, "w"), open_run(out, "r")
    assert "ros34pw2" in str(w.solver) and "jac_reuse" in str(r.solver)
    assert np.array_equal(w.t, r.t) and np.max(np.abs(w.x - r.x)) < 1e-4
    assert r.stats["lu"] < r.stats["steps"]  # the LU was reused
    capsys.readouterr()
    assert main([*base, "--solver", "ros34pw2", "--jac-reuse", "--run-id", "bad"]) != 0
    assert "jac_reuse" in capsys.readouterr().err


def test_python_m_entry_point():
    r = subprocess.run([sys.executable, "-m", "gridforming", "--help"], capture_output=True, text=True)
    assert r.returncode == 0 and "usage" in r.stdout
