"""A comparison plan and its execution: which cases, designs, scenarios, fidelities, network
forms and tunings; the matched tuning computed once; the runs stored in one HDF5 file; the
critical clearing times and the line-angle sweep; everything collected for the report.
"""

from __future__ import annotations

import json
import time
from dataclasses import dataclass, field
from functools import partial
from pathlib import Path

from ..cases import load_case
from ..errors import InputError
from . import designs as dz
from . import runner, warmup
from .scenarios import SCENARIOS, Scenario, fault_bus, with_line_xr


@dataclass
class CaseSpec:
    """A case of the plan: a built-in name with build options, a label, and what runs on it."""

    name: str
    label: str
    options: dict = field(default_factory=dict)
    fidelities: tuple[str, ...] = ("ideal", "lc")
    dynamic: bool = False  # also the dynamic network (ideal scenarios and the lc fault)
    scenarios: tuple[str, ...] | None = None  # None: every applicable scenario

    def build(self):
        case = load_case(self.name, **self.options)
        case.name = self.label
        return case


@dataclass
class Plan:
    cases: list[CaseSpec]
    designs: list[str] = field(default_factory=lambda: [d.key for d in dz.DESIGNS])
    scenarios: list[str] = field(default_factory=lambda: [s.key for s in SCENARIOS])
    tunings: tuple[str, ...] = ("default", "matched")
    tuning_case: str = "cigre-mv-der-island"  # the case the matched tuning is computed on
    tuning_reference: str = "dvoc"  # its default decay rate and static droop are the targets
    cct_cases: tuple[str, ...] = ("cigre-mv-der", "cigre-mv-der-island")  # CCTs at lc
    cct_range: tuple[float, float] = (0.05, 3.0)  # s: the bisection's bracket
    xr_case: str | None = "cigre-mv-der-island"  # line X/R sweep at ideal (None: skipped)
    xr_values: tuple[float, ...] = (10.0, 5.0, 2.0, 1.0, 0.5, 0.2)
    xr_designs: tuple[str, ...] = ("dvoc", "ph15", "droop", "ph-lvoc")

    def check(self) -> None:
        for key in self.designs:
            dz.design(key)
        names = [c.label for c in self.cases]
        for what in (self.tuning_case, self.xr_case, *self.cct_cases):
            if what is not None and what not in names:
                raise InputError(f'plan: case "{what}" is not among the plan\'s cases {names}')


def tune(case, plan: Plan, log) -> dict:
    """{design: tuning} for "matched": the reference design's default dominant decay rate and
    static droop on ``case`` as the targets (docs in :mod:`.designs`)."""
    ref = dz.design(plan.tuning_reference)
    target = dz.dominant_decay(case, ref, ref.params())
    droop = dz.static_droop_hz_pu(ref, ref.params())
    out = {"target_decay_rate": target, "target_droop_hz_pu": droop, "case": case.name,
           "reference": ref.key, "designs": {}}
    for key in plan.designs:
        d = dz.design(key)
        t = dz.matched(case, d, target, droop if d.droop else None)
        t["default_decay_rate"] = dz.dominant_decay(case, d, d.params())
        t["params"] = d.params(t)
        out["designs"][key] = t
        log(f"  matched {key}: scale {t['scale']:.4g}, decay {t['decay_rate']:.4g} 1/s "
            f"(default {t['default_decay_rate']:.4g}; target {target:.4g}; reached {t['reached']})")
    return out


def _start_warmup(plan: Plan, log) -> warmup.Warmup | None:
    """The forms after the first (``ideal`` on the algebraic network) compiled in a second process
    while the first runs (:mod:`.warmup`), on the first case that has them."""
    for spec in plan.cases:
        forms = [(f, "algebraic") for f in spec.fidelities if f != "ideal"]
        forms += [("ideal", "dynamic"), ("lc", "dynamic")] if spec.dynamic else []
        if forms:
            return warmup.start(spec.name, spec.options, plan.designs, forms, log)
    return None


def execute(plan: Plan, out_dir: Path, log=print) -> dict:
    """Run the plan; every run goes to ``out_dir/runs.h5``; returns the collected results."""
    plan.check()
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    h5 = out_dir / "runs.h5"
    if h5.exists():
        h5.unlink()
    t0 = time.perf_counter()
    cases = {c.label: c.build() for c in plan.cases}
    log(f"cases built ({time.perf_counter() - t0:.1f} s): "
        + ", ".join(f"{n} ({c.n_conv} converters)" for n, c in cases.items()))
    warm = _start_warmup(plan, log)
    tunings = {"default": {k: {"scale": 1.0, "params": dz.design(k).params()} for k in plan.designs}}
    tuning_info = None
    if "matched" in plan.tunings:
        log(f"matched tuning on {plan.tuning_case}:")
        tuning_info = tune(cases[plan.tuning_case], plan, log)
        tunings["matched"] = tuning_info["designs"]
    scs = [sc for sc in SCENARIOS if sc.key in plan.scenarios]
    records: list[runner.Record] = []
    for spec in plan.cases:
        case = cases[spec.label]
        mine: list[Scenario] = [s for s in scs if spec.scenarios is None or s.key in spec.scenarios]
        forms = [(f, "algebraic") for f in spec.fidelities]
        if spec.dynamic:
            forms += [("ideal", "dynamic"), ("lc", "dynamic")]
        for tuning in plan.tunings:
            for fid, net in forms:
                if warm is not None and (fid, net) in warm.forms:
                    warm.wait(partial(warmup.compile_rest, case, plan.designs, warm.forms))
                for key in plan.designs:
                    d = dz.design(key)
                    # the dynamic network: the ideal scenarios, and the fault at lc
                    sel = [s for s in mine if net == "algebraic" or fid == "ideal" or s.key == "fault"]
                    recs = runner.run_design(case, d, tunings[tuning][key]["params"], tuning, sel,
                                             fid, net, out=h5)
                    records += recs
                    if recs:
                        bad = [r.scenario for r in recs if r.verdict != "settled"]
                        log(f"{spec.label} {tuning} {fid}/{net} {key}: {len(recs)} runs, "
                            f"{sum(r.wall_s for r in recs):.1f} s"
                            + (f"; not settled: {', '.join(bad)}" if bad else ""))
    ccts = []
    for cname in plan.cct_cases:
        case = cases[cname]
        bus = fault_bus(case)
        for key in plan.designs:
            d = dz.design(key)
            if not d.supports("lc", "algebraic"):
                continue
            for tuning in plan.tunings:
                t1 = time.perf_counter()
                c = runner.critical_clearing_time(case, d, tunings[tuning][key]["params"], bus,
                                                  lo=plan.cct_range[0], hi=plan.cct_range[1])
                c.update(tuning=tuning, case=case.name, wall_s=time.perf_counter() - t1)
                ccts.append(c)
                log(f"CCT {case.name} {key} {tuning}: {c['cct_s']:.4g} s ({c['n_runs']} runs)")
    xr = []
    if plan.xr_case is not None:
        base = cases[plan.xr_case]
        for ratio in plan.xr_values:
            case = with_line_xr(base, ratio)
            for key in plan.xr_designs:
                recs = runner.run_design(case, dz.design(key), dz.design(key).params(), "default",
                                         [s for s in scs if s.key == "load-step"], "ideal", out=h5)
                for r in recs:
                    r.metrics["xr"] = ratio
                    r.metrics["dominant"] = _dominant(case, key)
                xr += recs
            log(f"X/R = {ratio:g} on {base.name}: {len(plan.xr_designs)} designs")
    result = {"plan": _plan_dict(plan), "records": [r.row() for r in records], "tuning": tuning_info,
              "tunings": tunings, "cct": ccts, "xr": [r.row() for r in xr],
              "cases": {n: {"n_conv": c.n_conv, "ratings_mva": c.converters.s_mva.tolist(),
                            "grid": len(c.sources) > 0, "converters": list(c.converters.names)}
                        for n, c in cases.items()},
              "wall_s": time.perf_counter() - t0, "store": str(h5)}
    (out_dir / "results.json").write_text(json.dumps(result, indent=1, default=_jsonable))
    return result


def _dominant(case, key: str) -> dict:
    from .. import metrics
    from ..smallsignal import small_signal
    from ..system import System

    d = dz.design(key)
    dm = metrics.dominant_mode(small_signal(System(case, d.controller, d.params()), form="ode"))
    return {k: (v if not isinstance(v, complex) else [v.real, v.imag]) for k, v in dm.items()}


def _plan_dict(plan: Plan) -> dict:
    return {"cases": [c.__dict__ for c in plan.cases], "designs": plan.designs,
            "scenarios": plan.scenarios, "tunings": list(plan.tunings),
            "tuning_case": plan.tuning_case, "tuning_reference": plan.tuning_reference,
            "cct_cases": list(plan.cct_cases), "xr_case": plan.xr_case, "xr_values": list(plan.xr_values)}


def _jsonable(o):
    import numpy as np

    if isinstance(o, np.generic):
        return o.item()
    if isinstance(o, np.ndarray):
        return o.tolist()
    if isinstance(o, complex):
        return [o.real, o.imag]
    if isinstance(o, tuple):
        return list(o)
    raise TypeError(f"not JSON serializable: {type(o).__name__}")
