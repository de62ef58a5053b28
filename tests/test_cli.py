"""Command line: --help, exit codes, run/show/plot round trip."""

from __future__ import annotations

import subprocess
import sys

import h5py
import numpy as np
import pytest

import gridforming as gf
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


def test_line_dynamics_option(tmp_path, capsys):
    """--line-dynamics in its text forms; a bad one is an input error (exit code 2) that says
    what is accepted."""
    from gridforming.dynamic import parse_line_dynamics

    assert parse_line_dynamics("all") == "all" and parse_line_dynamics("none") == "none"
    assert parse_line_dynamics("cutoff:5000") == {"cutoff_hz": 5000.0}
    assert parse_line_dynamics(" l1, l2 ,") == ["l1", "l2"]
    out = tmp_path / "ld.h5"
    base = ["run", "paper-smib", "--controller", "dvoc", "--network", "dynamic", "--solver", "rodas4",
            "--t-end", "0.05", "--quiet", "--out", str(out)]
    assert main([*base, "--line-dynamics", "cutoff:abc"]) == 2
    assert "cutoff:HZ needs a number" in capsys.readouterr().err
    assert main([*base, "--line-dynamics", ","]) == 2
    assert 'give "all", "none", "cutoff:HZ" or branch names' in capsys.readouterr().err
    assert main([*base, "--line-dynamics", "none", "--run-id", "qs"]) == 0
    run = gf.open_run(out, "qs")
    assert run.meta["line_dynamics"] == "none" and run.status == "complete"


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


# --------------------------------------------------------------------------- studies and packaging
def _cli(*args: str, cwd=None) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "gridforming.cli", *args], capture_output=True,
                          text=True, timeout=300, cwd=cwd)


def _studies() -> dict:
    import gridforming_studies

    return gridforming_studies.available()


def test_study_discovery_lists_the_studies_of_the_package():
    found = _studies()
    assert {"paper-smib", "ph15-smib"} <= set(found)
    assert found["paper-smib"][0] == "paper_smib" and found["paper-smib"][1].startswith("Reproduce")
    r = _cli("study", "--help")
    assert r.returncode == 0
    listing = r.stdout.split("studies:\n", 1)[1]
    assert [ln.split()[0] for ln in listing.splitlines() if ln.strip()] == list(found)


@pytest.mark.parametrize("name", sorted(_studies()))
def test_study_help_through_the_cli(name, tmp_path):
    """Every study imports as a module of gridforming_studies (its dataclasses need it registered
    in sys.modules) and answers its own --help, from a directory outside the repository."""
    r = _cli("study", name, "--help", cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    assert r.stdout.startswith(f"usage: gridforming study {name} ")
    assert "--out" in r.stdout and "--quick" in r.stdout
    assert not (tmp_path / "data").exists()


def test_unknown_study_exits_2_with_the_list(capsys):
    assert main(["study", "paper_smibb"]) == 2
    err = capsys.readouterr().err
    assert f'unknown study "paper_smibb" (available: {", ".join(_studies())})' in err


def _fake_studies(root, modules: dict[str, str], name: str):
    """A package ``name`` under ``root`` with studies/__init__.py's discovery."""
    from pathlib import Path

    import gridforming_studies

    pkg = root / name
    pkg.mkdir()
    (pkg / "__init__.py").write_text(Path(gridforming_studies.__file__).read_text())
    for mod, src in modules.items():
        (pkg / f"{mod}.py").write_text(src)
    return name


NEW_STUDY = '''"""A study added later: records its argv."""
import json
from pathlib import Path

STUDY = "microgrid-comparison"


def main(argv=None):
    out = Path(argv[argv.index("--out") + 1])
    out.mkdir(parents=True, exist_ok=True)
    (out / "argv.json").write_text(json.dumps(argv))
    return 0
'''


def test_a_new_study_module_is_discovered_without_editing_the_cli(tmp_path, monkeypatch, capsys):
    import gridforming.cli as cli

    pkg = _fake_studies(tmp_path, {"microgrid_comparison": NEW_STUDY, "_helper": "X = 1\n",
                                   "notastudy": "def main(argv):\n    return 0\n"}, "fake_gf_studies_new")
    monkeypatch.syspath_prepend(str(tmp_path))
    monkeypatch.setattr(cli, "STUDIES", pkg)
    with pytest.raises(SystemExit) as ei:
        main(["study", "--help"])
    assert ei.value.code == 0
    out = capsys.readouterr().out
    assert "microgrid-comparison  " in out and "A study added later" in out
    assert "notastudy" not in out and "_helper" not in out
    work = tmp_path / "cwd"
    work.mkdir()
    monkeypatch.chdir(work)
    # default --out: data/results/<module> under the current directory; options after NAME pass on
    assert main(["study", "--quick", "microgrid-comparison", "--fidelity", "lc"]) == 0
    import json

    argv = json.loads((work / "data" / "results" / "microgrid_comparison" / "argv.json").read_text())
    assert argv == ["--out", str(work / "data" / "results" / "microgrid_comparison"), "--quick",
                    "--fidelity", "lc"]
    assert main(["study", "microgrid-comparison", "--out", str(tmp_path / "o")]) == 0
    assert json.loads((tmp_path / "o" / "argv.json").read_text()) == ["--out", str(tmp_path / "o")]


def test_study_package_missing_or_inconsistent(tmp_path, monkeypatch, capsys):
    import gridforming.cli as cli

    monkeypatch.setattr(cli, "STUDIES", "gridforming_studies_not_installed")
    assert main(["study", "paper-smib"]) == 2
    assert 'no studies: the package "gridforming_studies_not_installed"' in capsys.readouterr().err
    monkeypatch.chdir(tmp_path)
    pkg = _fake_studies(tmp_path, {"a": NEW_STUDY, "b": NEW_STUDY}, "fake_gf_studies_twice")
    monkeypatch.syspath_prepend(str(tmp_path))
    monkeypatch.setattr(cli, "STUDIES", pkg)
    assert main(["study", "microgrid-comparison"]) == 2
    assert 'study "microgrid-comparison" is declared by two modules: a and b' in capsys.readouterr().err


def test_pyproject_lists_every_package():
    """pyproject.toml lists the packages (the mapped networks/ and studies/ cannot be found by
    setuptools' find): every folder of gridforming/ with Python files must be listed."""
    import tomllib
    from pathlib import Path

    root = Path(__file__).resolve().parents[1]
    cfg = tomllib.loads((root / "pyproject.toml").read_text())["tool"]["setuptools"]
    listed = set(cfg["packages"])
    want = {".".join(p.parent.relative_to(root).parts) for p in (root / "gridforming").rglob("*.py")
            if "__pycache__" not in p.parts}
    assert want - listed == set(), "add these packages to pyproject.toml [tool.setuptools] packages"
    assert cfg["package-dir"] == {"gridforming_networks": "networks", "gridforming_studies": "studies"}
    assert listed - want == {"gridforming_networks", "gridforming_studies"}
    for folder in ("networks", "studies"):
        assert (root / folder / "__init__.py").is_file()


def test_license_is_an_spdx_expression():
    import tomllib
    from pathlib import Path

    cfg = tomllib.loads((Path(__file__).resolve().parents[1] / "pyproject.toml").read_text())
    assert cfg["project"]["license"] == "MIT"
    assert any(r.startswith("setuptools>=") and int(r.split(">=")[1].split(".")[0]) >= 77
               for r in cfg["build-system"]["requires"])


# --------------------------------------------------------------------------- run: the store first
_HOLDER = """
import sys
import h5py
f = h5py.File(sys.argv[1], "a")
print("ready", flush=True)
sys.stdin.read()
"""


def _simulate_module():
    """The module gridforming.simulate (the package attribute of that name is the function)."""
    import importlib

    return importlib.import_module("gridforming.simulate")


@pytest.fixture
def fake_simulate(monkeypatch):
    """gridforming.simulate.simulate replaced by a synthetic run (no computing); records its calls."""
    from test_results_and_plots import synthetic_run

    sim = _simulate_module()

    calls = []

    def fake(case, controller, params, **kw):
        calls.append(kw)
        return synthetic_run(2, nt=kw["t_end"] and int(kw["t_end"] * 100) + 1, run_id=kw["run_id"] or "gen")

    monkeypatch.setattr(sim, "simulate", fake)
    return calls


def _store_with(path, *runs):
    from gridforming.store import write_run

    for r in runs:
        write_run(path, r)
    return path


def test_run_checks_the_store_before_simulating(tmp_path, capsys, fake_simulate):
    """A missing directory, a taken run id or a store locked by another process: exit 3 at once,
    nothing simulated (before: reported after the simulation)."""
    from test_results_and_plots import synthetic_run

    base = ["run", "paper-smib", "--t-end", "1", "--quiet"]
    assert main([*base, "--out", str(tmp_path / "nodir" / "runs.h5")]) == 3
    assert "its directory" in capsys.readouterr().err and fake_simulate == []
    out = _store_with(tmp_path / "runs.h5", synthetic_run(2, run_id="r1"))
    assert main([*base, "--out", str(out), "--run-id", "r1"]) == 3
    err = capsys.readouterr().err
    assert 'run "r1" already exists' in err and "--overwrite" in err and fake_simulate == []
    holder = subprocess.Popen([sys.executable, "-c", _HOLDER, str(out)], stdin=subprocess.PIPE,
                              stdout=subprocess.PIPE, text=True)
    try:
        assert holder.stdout.readline().strip() == "ready"
        assert main([*base, "--out", str(out), "--run-id", "r2"]) == 3
        assert f"{out} is in use by another process" in capsys.readouterr().err
    finally:
        holder.stdin.close()
        holder.wait(timeout=30)
    assert fake_simulate == []


def test_run_overwrite(tmp_path, capsys, fake_simulate):
    from gridforming.store import list_runs, open_run

    out = tmp_path / "runs.h5"
    base = ["run", "paper-smib", "--out", str(out), "--run-id", "r1", "--quiet"]
    assert main([*base, "--t-end", "1"]) == 0
    assert main([*base, "--t-end", "2"]) == 3
    assert main([*base, "--t-end", "2", "--overwrite"]) == 0
    assert [r["run_id"] for r in list_runs(out)] == ["r1"]
    assert open_run(out, "r1").t.shape == (201,)
    assert len(fake_simulate) == 2


@pytest.mark.parametrize("kind,code", [("failed", 1), ("interrupted", 130)])
def test_run_failed_or_interrupted_saves_the_partial_run(tmp_path, capsys, monkeypatch, kind, code):
    from test_results_and_plots import synthetic_run

    from gridforming.errors import Interrupted, SimulationError
    from gridforming.store import open_run

    sim = _simulate_module()

    def fake(case, controller, params, **kw):
        run = synthetic_run(2, nt=11, run_id=kw["run_id"])
        run.status = kind
        raise (SimulationError if kind == "failed" else Interrupted)("stopped at t = 0.1 s", run=run)

    monkeypatch.setattr(sim, "simulate", fake)
    out = tmp_path / "runs.h5"
    assert main(["run", "paper-smib", "--t-end", "1", "--out", str(out), "--run-id", "p", "--quiet"]) == code
    assert f"stopped at t = 0.1 s; partial run p saved to {out}" in capsys.readouterr().err
    assert open_run(out, "p").status == kind


def test_run_prints_a_non_settled_verdict(tmp_path, capsys):
    """100x the rating as a set-point: dVOC loses synchronism.  The run completes (exit 0: the
    verdict is a finding, not a program failure) but the summary and stderr say so."""
    out = tmp_path / "runs.h5"
    code = main(["run", "paper-smib", "--controller", "dvoc", "--event", "setpoint@1:converter=vsc,p_mw=600",
                 "--t-end", "4", "--out", str(out), "--run-id", "big", "--quiet"])
    assert code == 0
    cap = capsys.readouterr()
    assert "verdict: LOST SYNCHRONISM, not a settled operating point: frequency spread" in cap.out
    assert "gridforming: warning: run big verdict: LOST SYNCHRONISM" in cap.err
    assert main(["show", str(out)]) == 0
    assert "lost synchronism" in capsys.readouterr().out


# --------------------------------------------------------------------------- show
def _table(text: str) -> list[dict]:
    """The rows of a printed table (columns split on runs of two or more spaces)."""
    import re

    lines = [ln for ln in text.splitlines() if ln.strip()]
    head = re.split(r"\s{2,}", lines[0].strip())
    rows = []
    for ln in lines[1:]:
        cells = re.split(r"\s{2,}", ln.strip())
        if len(cells) == len(head):
            rows.append(dict(zip(head, cells)))
    return rows


def test_show_labels_status_and_record_and_lists_controllers_and_fidelity(tmp_path, capsys):
    from test_results_and_plots import synthetic_run

    failed = synthetic_run(3, run_id="bad", verdict=("solver failure", "overflow"))
    failed.status = "failed"
    out = _store_with(tmp_path / "runs.h5", synthetic_run(2, run_id="good"), failed,
                      synthetic_run(2, run_id="cut"))
    with h5py.File(out, "r+") as f:  # as if the write of "cut" was killed before its last step
        f["runs/cut"].attrs["complete"] = False
    assert main(["show", str(out)]) == 0
    rows = {r["run_id"]: r for r in _table(capsys.readouterr().out)}
    assert set(rows) == {"good", "bad", "cut"}
    assert rows["good"]["simulation"] == "complete" and rows["good"]["record"] == "ok"
    assert rows["bad"]["simulation"] == "failed" and rows["bad"]["record"] == "ok"
    assert rows["bad"]["verdict"] == "solver failure"
    assert rows["cut"]["record"] == "INCOMPLETE (write interrupted)"
    assert all(r["controllers"] == "dvoc" and r["fidelity"] == "ideal" for r in rows.values())
    assert "complete" not in rows["good"] or "True" not in rows["good"].values()


def test_show_mixed_controllers_are_counted():
    from gridforming.cli import _kinds

    assert _kinds(["dvoc", "dvoc", "droop"]) == "dvoc x2, droop x1"
    assert _kinds(["lc"]) == "lc" and _kinds([]) == "?"


def test_show_into_a_closed_pipe_is_quiet(tmp_path):
    """`gridforming show runs.h5 | head -1`: the reader is gone before the output is written;
    no BrokenPipeError traceback, exit 0."""
    import os

    from test_results_and_plots import synthetic_run

    out = _store_with(tmp_path / "runs.h5", *[synthetic_run(2, run_id=f"r{k}") for k in range(3)])
    rd, wr = os.pipe()
    os.close(rd)  # the reader has already exited
    try:
        proc = subprocess.run([sys.executable, "-m", "gridforming.cli", "show", str(out)], stdout=wr,
                              stderr=subprocess.PIPE, text=True, timeout=300)
    finally:
        os.close(wr)
    assert proc.returncode == 0, proc.stderr
    assert "Traceback" not in proc.stderr and "BrokenPipe" not in proc.stderr


# --------------------------------------------------------------------------- plot
def test_plot_all_writes_per_converter_figures_above_eight(tmp_path, capsys):
    from test_results_and_plots import synthetic_run

    out = _store_with(tmp_path / "runs.h5", synthetic_run(10, run_id="ten"))
    assert main(["plot", str(out), "--out-dir", str(tmp_path / "a")]) == 0
    assert [p.name for p in (tmp_path / "a").glob("*.png")] == ["ten_overview.png"]
    assert main(["plot", str(out), "--out-dir", str(tmp_path / "b"), "--all"]) == 0
    assert len(list((tmp_path / "b").glob("*.png"))) == 11


# --------------------------------------------------------------------------- numba cache housekeeping
def _fake_package(root):
    """A package with compiled-code sources and numba cache files of its own, next to those of
    another package in the same NUMBA_CACHE_DIR."""
    import hashlib
    import os

    pkg = root / "fakegf"
    (pkg / "sub").mkdir(parents=True)
    (pkg / "__init__.py").write_text("")
    (pkg / "mod.py").write_text("import numba\n")
    (pkg / "sub" / "kern.py").write_text("import numba\n")

    def sub(d):
        p = os.path.abspath(d)
        return f"{os.path.basename(p)}_{hashlib.sha1(p.encode()).hexdigest()}"

    nc = root / "numba_cache"
    ours = [nc / sub(pkg) / "mod.g-7.py311.nbi", nc / sub(pkg / "sub") / "kern.h-1.py311.0.nbc",
            nc / sub(pkg) / "mod.f-3.py311.0.nbc"]
    # the in-tree cache is the other configuration's (numba does not look there while
    # NUMBA_CACHE_DIR is set; it has its own stamp): left alone, like other packages' files
    theirs = [pkg / "__pycache__" / "mod.cpython-311.pyc", nc / "otherpkg_0123abcd" / "mod.f-3.py311.nbi",
              nc / "loose.f-1.py311.nbi", nc / sub(pkg) / "unrelated.f-1.py311.nbi",
              pkg / "__pycache__" / "mod.f-3.py311.nbi", pkg / "__pycache__" / "mod.f-3.py311.0.nbc"]
    for f in ours + theirs:
        f.parent.mkdir(parents=True, exist_ok=True)
        f.write_bytes(b"x")
    return pkg, nc, ours, theirs


def test_numba_cache_cleans_only_this_packages_files(tmp_path, monkeypatch):
    """A source change deletes this package's cache files in its own folders of NUMBA_CACHE_DIR and
    nothing else (before: every *.nbi / *.nbc under NUMBA_CACHE_DIR, and the in-tree cache of the
    configuration without NUMBA_CACHE_DIR, which then recompiled everything)."""
    import warnings

    from gridforming import _numba_cache as nc_mod

    pkg, nc, ours, theirs = _fake_package(tmp_path)
    monkeypatch.setattr(nc_mod, "PKG", pkg)
    monkeypatch.setenv("NUMBA_CACHE_DIR", str(nc))
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert nc_mod.ensure_consistent() is True
    assert [f for f in ours if f.exists()] == []
    assert all(f.exists() for f in theirs)
    ours[0].write_bytes(b"x")  # compiled again
    assert nc_mod.ensure_consistent() is False and ours[0].exists()  # stamp current: nothing deleted
    (pkg / "mod.py").write_text("import numba  # edited\n")
    assert nc_mod.ensure_consistent() is True and not ours[0].exists()
    assert all(f.exists() for f in theirs)


def test_numba_cache_warns_when_it_cannot_delete_or_write_the_stamp(tmp_path, monkeypatch):
    from pathlib import Path

    from gridforming import _numba_cache as nc_mod

    pkg, nc, ours, _ = _fake_package(tmp_path)
    monkeypatch.setattr(nc_mod, "PKG", pkg)
    monkeypatch.setenv("NUMBA_CACHE_DIR", str(nc))
    real_unlink, real_write = Path.unlink, Path.write_text

    def refuse_unlink(self, *a, **k):
        if self.suffix in (".nbi", ".nbc"):
            raise PermissionError(13, "Permission denied", str(self))
        return real_unlink(self, *a, **k)

    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(Path, "unlink", refuse_unlink)
        with pytest.warns(nc_mod.NumbaCacheWarning, match=r"could not delete 3 stale numba cache file\(s\)"
                                                          r".*Permission denied"):
            nc_mod.ensure_consistent()
    assert all(f.exists() for f in ours)
    assert nc_mod.ensure_consistent() is True  # no stamp was written: retried, now deleted

    def refuse_write(self, *a, **k):
        if self.name == nc_mod.STAMP:
            raise OSError(30, "Read-only file system", str(self))
        return real_write(self, *a, **k)

    (pkg / "mod.py").write_text("import numba  # edited\n")
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(Path, "write_text", refuse_write)
        with pytest.warns(nc_mod.NumbaCacheWarning, match="cannot write the numba cache stamp .*Read-only"):
            nc_mod.ensure_consistent()


def test_ctrl_c_outside_a_run_is_reported(monkeypatch, capsys):
    """A KeyboardInterrupt (e.g. deferred while a run was saved) exits 130 with its message, or
    "interrupted" when it has none."""
    import gridforming.cli as cli

    def bare(args):
        raise KeyboardInterrupt

    def saved(args):
        raise KeyboardInterrupt('interrupted while saving: run "r" was saved completely to x.h5')

    monkeypatch.setattr(cli, "cmd_cases", bare)
    assert main(["cases"]) == 130
    assert capsys.readouterr().err == "gridforming: interrupted\n"
    monkeypatch.setattr(cli, "cmd_cases", saved)
    assert main(["cases"]) == 130
    err = capsys.readouterr().err
    assert err == 'gridforming: interrupted while saving: run "r" was saved completely to x.h5\n'
