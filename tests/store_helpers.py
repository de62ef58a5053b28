"""Shared helpers of the run-store tests (test_store.py, test_store_recovery.py): a small case,
runs with known contents, equality checks and the two-run store of the ``two_runs`` fixture."""

from __future__ import annotations

from dataclasses import fields

import numpy as np

from gridforming import __version__, store
from gridforming.case import CaseBuilder, Dispatch
from gridforming.results import SIGNALS, Run
from gridforming.store import writing

COMMIT = "0123456789abcdef0123456789abcdef01234567"
_REAL_GIT_COMMIT = writing._git_commit


def no_git(monkeypatch):
    """Tests never call git (each store test module applies this to every test); the fallback is
    tested separately."""
    monkeypatch.setattr(writing, "_git_commit", lambda: COMMIT)


def make_case(name: str = "two-bus Zürich"):
    case = (
        CaseBuilder(name, s_base_mva=100.0, f0_hz=50.0, description="test case")
        .bus("b1", 20.0)
        .bus("b2", 20.0)
        .line("l12", "b1", "b2", r=0.01, x=0.05, b=0.002)
        .load("ld2", "b2", p=0.8, q=0.3)
        .source("grid", "b1", v=1.02 + 0.01j, z=0.001 + 0.02j)
        .converter("c1", "b1", s_mva=50.0, z=0.01 + 0.1j, p=0.3, q=0.05)
        .converter("c2", "b2", s_mva=80.0, z=0.02 + 0.15j, vm=1.01, mode="pv")
        .build()
    )
    case.dispatch = Dispatch(
        v_bus=np.array([1.02 + 0.01j, 0.98 - 0.04j]),
        v_conv=np.array([1.03 + 0.02j, 1.01 - 0.03j]),
        s_conv=np.array([0.3 + 0.05j, 0.4 + 0.1j]),
        s_src=np.array([0.1 + 0.2j]),
        iterations=4,
        method="newton",
    )
    case.meta = {"origin": "unit test", "year": 2024}
    return case


def make_run(run_id: str, seed: int, nt: int = 400, **kw) -> Run:
    rng = np.random.default_rng(seed)
    t = np.sort(rng.uniform(0.0, 2.0, nt))
    x = rng.standard_normal((nt, 6))
    signals = rng.standard_normal((nt, len(SIGNALS), 2))
    signals[:, SIGNALS.index("H"), 1] = np.nan  # controller without storage function
    args = dict(
        run_id=run_id,
        case=make_case(),
        controllers=["ph_lvoc", "dvoc"],
        params=rng.standard_normal((2, 5)),
        param_names={"ph_lvoc": ["eta", "mu", "k_v"], "dvoc": ["eta", "alpha"]},
        t=t,
        x=x,
        state_names=[f"c{k}.{s}" for k in (1, 2) for s in ("v_alpha", "v_beta", "θ")],
        state_units=["pu", "pu", "rad"] * 2,
        signals=signals,
        events=[
            {"kind": "trip", "t": 0.5, "branch": "l12", "reclose": None},
            {"kind": "setpoint", "t": np.float64(1.0), "converter": "c1", "P": np.float32(0.4),
             "z": 0.1 + 0.2j, "window": (0.1, 0.2), "profile": np.array([1 + 2j, 3 - 4j])},
        ],
        solver={"name": "dopri5", "rtol": 1e-6, "atol": 1e-9, "max_step": np.float64(1e-3)},
        stats={"steps": np.int64(1234), "rejected": 5, "network_factorizations": 3},
        wall_time_s=1.25,
        meta={"version": __version__, "t_end": 2.0, "flags": [True, False],
              "controller_columns": {"ph_lvoc": ["C_RHO", "C_THETA"]}, "note": None},
    )
    args.update(kw)
    return Run(**args)


def assert_same(a, b, where="run"):
    """Equality of values including their types; arrays bit-identical."""
    if isinstance(a, np.ndarray):
        assert isinstance(b, np.ndarray), where
        assert a.dtype == b.dtype and a.shape == b.shape, where
        assert a.tobytes() == b.tobytes(), where
    elif isinstance(a, dict):
        assert isinstance(b, dict) and list(a) == list(b), where
        for k in a:
            assert_same(a[k], b[k], f"{where}.{k}")
    elif isinstance(a, list | tuple):
        assert type(a) is type(b) and len(a) == len(b), where
        for i, (u, v) in enumerate(zip(a, b)):
            assert_same(u, v, f"{where}[{i}]")
    else:
        assert type(a) is type(b), f"{where}: {type(a)} != {type(b)}"
        assert a == b or (a != a and b != b), f"{where}: {a!r} != {b!r}"


def assert_run_equal(a: Run, b: Run) -> None:
    for f in fields(Run):
        if f.name == "case":
            assert_same(a.case.to_dict(), b.case.to_dict(), "case")
            assert_same(a.case.meta, b.case.meta, "case.meta")
        else:
            assert_same(getattr(a, f.name), getattr(b, f.name), f.name)


def file_bytes(path) -> bytes:
    with open(path, "rb") as fh:
        return fh.read()


def save_two_runs(tmp_path):
    """A store with two saved runs: (path, run-a, run-b) (the ``two_runs`` fixture)."""
    path = tmp_path / "runs.h5"
    r1, r2 = make_run("run-a", 1), make_run("run-b", 2, nt=37)
    assert store.write_run(path, r1) == "run-a"
    assert r2.save(path) == "run-b"
    return path, r1, r2
