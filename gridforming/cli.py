"""Command line: ``gridforming {demo,run,study,fleet,cases,show,plot} ...`` (``--help`` on each).

Exit codes: 0 success, 1 simulation failed (partial run saved), 2 bad
input or usage, 3 store error (unwritable, locked, unreadable or foreign store, duplicate or
missing run; checked before a simulation starts), 130 interrupted (Ctrl-C).

A run that reaches t_end exits 0 whatever its stability verdict: the verdict ("settled", "lost
synchronism", "voltage out of band", ...) is a finding about the system, not a failure of the
program, and sweeps over unstable settings must not stop.  It is printed with its reason in the
summary, and a verdict other than "settled" is also repeated as a warning on stderr.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from . import __version__

EXIT_OK, EXIT_SIM, EXIT_INPUT, EXIT_STORE = 0, 1, 2, 3
EXIT_INTERRUPTED = 130  # 128 + SIGINT, the shell convention


def _value(text: str):
    for conv in (int, float):
        try:
            return conv(text)
        except ValueError:
            pass
    return text


def _params(items: list[str]) -> tuple[dict, dict]:
    """NAME=VALUE (all converters) or CONVERTER.NAME=VALUE (one converter)."""
    from .errors import InputError

    glob, per = {}, {}
    for it in items or []:
        key, eq, val = it.partition("=")
        if not eq or not key:
            raise InputError(f'--param "{it}": expected NAME=VALUE or CONVERTER.NAME=VALUE')
        if "." in key:
            conv, _, name = key.rpartition(".")
            per.setdefault(conv, {})[name] = _value(val)
        else:
            glob[key] = _value(val)
    return glob, per


def _print_table(rows: list[dict]) -> None:
    if not rows:
        return
    keys = list(rows[0])
    width = {k: max(len(k), *(len(_fmt(r[k])) for r in rows)) for k in keys}
    print("  ".join(k.ljust(width[k]) for k in keys).rstrip())
    for r in rows:
        print("  ".join(_fmt(r[k]).ljust(width[k]) for k in keys).rstrip())


def _fmt(v) -> str:
    if isinstance(v, float):
        return f"{v:.5g}"
    return str(v)


def cmd_cases(args) -> int:
    from .cases import list_cases

    for name, desc in list_cases().items():
        print(f"{name:<22} {desc}")
    return EXIT_OK


def cmd_run(args) -> int:
    from .cases import load_case
    from .dynamic import parse_line_dynamics
    from .errors import Interrupted, SimulationError, StoreError
    from .events import parse_event
    from .simulate import simulate
    from .store import check_writable, save_or_recover

    check_writable(args.out, args.run_id, args.overwrite)  # before minutes of computing
    case = load_case(args.case)
    glob, per = _params(args.param)
    events = [parse_event(s) for s in args.event or []]
    try:
        run = simulate(case, args.controller, glob, converter_params=per, t_end=args.t_end,
                       events=events, solver=args.solver, rtol=args.rtol, atol=args.atol,
                       dt_out=args.dt_out, run_id=args.run_id, progress=not args.quiet,
                       network=args.network, fidelity=args.fidelity,
                       line_dynamics=parse_line_dynamics(args.line_dynamics),
                       solver_options={"jac_reuse": True} if args.jac_reuse else None)
    except (SimulationError, Interrupted) as exc:
        if exc.run is None:
            raise
        try:
            save_or_recover(args.out, exc.run, overwrite=args.overwrite)
        except StoreError:
            print(f"gridforming: {exc}", file=sys.stderr)  # what happened to the run, then why not saved
            raise
        raise type(exc)(f"{exc}; partial run {exc.run.run_id} saved to {args.out}", run=exc.run) from None
    try:
        save_or_recover(args.out, run, overwrite=args.overwrite)
    except StoreError:
        print(run.summary())  # the results are shown even when the store refused them
        raise
    print(run.summary())
    print(f"saved run {run.run_id} to {args.out}")
    verdict = run.meta.get("verdict")
    if verdict and verdict != "settled":
        print(f"gridforming: warning: run {run.run_id} {run.verdict_line()}", file=sys.stderr)
    if args.plot_dir:
        from .plotting import plot_run

        for p in plot_run(run, args.plot_dir):
            print(f"figure {p}")
    return EXIT_OK


def cmd_demo(args) -> int:
    """The main job: the head-to-head comparison on cigre-mv-der-island (PH-LVOC local and network
    gradient, dVOC, [15], droop; a 30 % load step at the ideal fidelity, and the load step and a
    150 ms bolted fault at lc with current limiting), ending with its metrics table; the quick
    version of `gridforming study microgrid-comparison`.  The paper's reproduction is
    `gridforming study paper-smib`."""
    from gridforming_studies import microgrid_comparison

    argv = ["--quick", "--out", args.out_dir] + (["--no-figures"] if args.no_figures else [])
    return int(microgrid_comparison.main(argv) or 0)


def _kinds(names: list[str]) -> str:
    """'dvoc' for one kind, 'dvoc x3, droop x2' for several (in first-seen order)."""
    counts: dict[str, int] = {}
    for n in names:
        counts[n] = counts.get(n, 0) + 1
    if not counts:
        return "?"
    if len(counts) == 1:
        return next(iter(counts))
    return ", ".join(f"{n} x{c}" for n, c in counts.items())


def show_rows(rows: list[dict]) -> list[dict]:
    """The table of ``gridforming show``: one row per stored run, the simulation's status and the
    stored record's completeness in separate, unambiguous columns."""
    return [{
        "run_id": r["run_id"], "case": r["case"], "controllers": _kinds(r.get("controllers", [])),
        "fidelity": _kinds(r.get("fidelity", [])),
        "simulation": r["status"] or "?",  # complete (reached t_end) / failed / interrupted
        "verdict": r.get("verdict") or "-",
        "record": "ok" if r["complete"] else "INCOMPLETE (write interrupted)",
        "samples": r["n_samples"], "t_end_s": r["t_end"], "wall_s": r["wall_time_s"],
        "created": r["created"], "version": r["version"], "git_commit": r["git_commit"][:12],
    } for r in rows]


def cmd_show(args) -> int:
    from .store import list_runs, open_run

    runs = list_runs(args.file)
    _print_table(show_rows(runs))
    print("simulation: complete = reached t_end, failed, interrupted; record: ok = the stored run is "
          "whole, INCOMPLETE = its write was interrupted (cannot be opened)")
    if args.run_id:
        print()
        print(open_run(args.file, args.run_id).summary())
    return EXIT_OK


def cmd_plot(args) -> int:
    from .plotting import plot_run
    from .store import list_runs, open_run

    ids = [args.run_id] if args.run_id else [r["run_id"] for r in list_runs(args.file)
                                             if r.get("complete", True)]
    out = args.out_dir or str(Path(args.file).with_suffix("")) + "_figures"
    for rid in ids:
        for p in plot_run(open_run(args.file, rid), out, per_converter=True if args.all else None):
            print(p)
    return EXIT_OK


STUDIES = "gridforming_studies"  # the package the studies are found in (studies/ in the repository)


def _studies() -> dict[str, tuple[str, str]]:
    """{study name: (module, description)} of the studies package (InputError if it is missing)."""
    import importlib

    from .errors import InputError

    try:
        pkg = importlib.import_module(STUDIES)
    except ModuleNotFoundError as exc:
        if exc.name != STUDIES:
            raise
        raise InputError(f'no studies: the package "{STUDIES}" (the repository\'s studies/ folder) '
                         "is not installed; reinstall gridforming (pip install . from a checkout)") from None
    try:
        return pkg.available()
    except ValueError as exc:
        raise InputError(f"studies: {exc}") from None


def _study_list() -> str:
    try:
        found = _studies()
    except Exception as exc:  # --help must work without the studies
        return f"studies: none ({exc})"
    rows = [f"  {name:<22} {desc}" for name, (_, desc) in found.items()]
    return "studies:\n" + "\n".join(rows or ["  (none)"])


def cmd_study(args) -> int:
    """Run a study of the package gridforming_studies (the repository's studies/): its main(argv)
    with --out (default: ./data/results/<module>, under the current directory), --quick and the
    options after NAME."""
    import importlib

    from .errors import InputError

    found = _studies()
    if args.name not in found:
        raise InputError(f'unknown study "{args.name}" (available: {", ".join(found) or "none"})')
    modname = found[args.name][0]
    mod = importlib.import_module(f"{STUDIES}.{modname}")
    main_ = getattr(mod, "main", None)
    if not callable(main_):
        raise InputError(f'study "{args.name}" ({STUDIES}.{modname}): no main(argv) function')
    rest = list(args.args or [])
    argv = []
    if not any(a == "--out" or a.startswith("--out=") for a in rest):
        argv += ["--out", args.out or str(Path.cwd() / "data" / "results" / modname)]
    if args.quick and "--quick" not in rest:
        argv.append("--quick")
    argv += rest
    prog = sys.argv[0]
    sys.argv[0] = f"gridforming study {args.name}"  # the study's own --help and usage lines
    try:
        return int(main_(argv) or 0)
    finally:
        sys.argv[0] = prog


def build_parser() -> argparse.ArgumentParser:
    from .controllers import CONTROLLERS
    from .solvers import SOLVERS

    p = argparse.ArgumentParser(prog="gridforming", description=__doc__.splitlines()[0],
                                formatter_class=argparse.RawDescriptionHelpFormatter,
                                epilog="exit codes: 0 ok (a completed run, whatever its verdict), 1 "
                                       "simulation failed, 2 bad input, 3 store error, 130 interrupted")
    p.add_argument("--version", action="version", version=f"gridforming {__version__}")
    sub = p.add_subparsers(dest="command", required=True, metavar="COMMAND")

    d = sub.add_parser("demo", help="run the main job: the controller comparison on cigre-mv-der-island",
                       description=cmd_demo.__doc__)
    d.add_argument("--out-dir", default="data/results/demo", help="output folder (default: %(default)s)")
    d.add_argument("--no-figures", action="store_true", help="skip the figures")
    d.add_argument("--quiet", action="store_true", help="(kept for compatibility; the job prints a log)")
    d.set_defaults(func=cmd_demo)

    r = sub.add_parser("run", help="simulate a case", description="Simulate CASE and store the run.",
                       epilog="event SPEC: KIND@T[:key=value,...], e.g. setpoint@1:converter=vsc,"
                              "p_mw=2.5,q_mvar=0  sag@0.5:residual=0.2,duration=0.2  phase@0.5:deg=15"
                              "  freq@1:df=0.1  load@1:scale=1.2  trip@1:branch=NAME,reclose_after=0.2"
                              "  fault@1:bus=NAME,x=1e-3,duration=0.15  convtrip@1:converter=NAME")
    r.add_argument("case", help="built-in case name (see `gridforming cases`; mesh:N[:SEED])")
    r.add_argument("--controller", choices=sorted(CONTROLLERS), default="ph-lvoc")
    r.add_argument("--param", action="append", metavar="NAME=VALUE",
                   help="controller parameter for all converters, or CONVERTER.NAME=VALUE")
    r.add_argument("--event", action="append", metavar="SPEC", help="an event (repeatable)")
    r.add_argument("--t-end", type=float, required=True, help="simulated time in s")
    r.add_argument("--out", required=True,
                   help="HDF5 file to append the run to (checked before the simulation starts)")
    r.add_argument("--run-id", default=None)
    r.add_argument("--overwrite", action="store_true", help="replace a stored run of the same --run-id")
    r.add_argument("--solver", choices=SOLVERS, default="dopri5",
                   help="integrator (default %(default)s; stiff models: rodas4 or ros34pw2)")
    r.add_argument("--jac-reuse", action="store_true",
                   help="rodas4: keep the Jacobian and its LU while the step size is held")
    r.add_argument("--rtol", type=float, default=1e-6, help="relative tolerance (default %(default)s)")
    r.add_argument("--atol", type=float, default=1e-8, help="absolute tolerance (default %(default)s)")
    r.add_argument("--dt-out", type=float, default=None, help="output sampling in s (default 1 ms)")
    r.add_argument("--network", choices=("algebraic", "dynamic"), default="algebraic",
                   help="network model (dynamic: RL lines and bus capacitances; needs --solver rodas4 "
                        "or ros34pw2)")
    r.add_argument("--line-dynamics", default="all", metavar="WHICH",
                   help="--network dynamic: which branches keep their RL dynamics: all (default), "
                        "none, cutoff:HZ (quasi-static above that LC resonance) or branch names "
                        "separated by commas")
    r.add_argument("--fidelity", choices=("ideal", "lc"), default="ideal",
                   help="converter model: ideal (the outer loop's voltage behind z_c) or lc (LC filter, "
                        "cascaded PI loops; stiff: use --solver rodas4); inner parameters such as "
                        "limiter=saturation+virtual-impedance or i_max=1.2 go in --param")
    r.add_argument("--plot-dir", default=None, help="also write PNG figures here")
    r.add_argument("--quiet", action="store_true", help="no progress bar")
    r.set_defaults(func=cmd_run)

    st = sub.add_parser("study", help="run a study (paper reproduction, ...)",
                        description="Run a study: a module of the package gridforming_studies (the "
                                    "repository's studies/).\nOptions after NAME go to the study: "
                                    "`gridforming study NAME --help` lists them.",
                        epilog=_study_list(), formatter_class=argparse.RawDescriptionHelpFormatter)
    st.add_argument("name", metavar="NAME", help="the study (listed below)")
    st.add_argument("--out", default=None,
                    help="output folder (default: data/results/<study module> in the current directory)")
    st.add_argument("--quick", action="store_true", help="reduced resolution")
    st.add_argument("args", nargs=argparse.REMAINDER, metavar="...",
                    help="options of the study itself (e.g. --quick, --out DIR, --fidelity lc)")
    st.set_defaults(func=cmd_study)

    from .fleet.cli import add_parser as add_fleet

    add_fleet(sub)

    c = sub.add_parser("cases", help="list built-in cases", description="List the built-in cases.")
    c.set_defaults(func=cmd_cases)

    s = sub.add_parser("show", help="list the runs in a file",
                       description="List runs in FILE.h5: case, controllers, fidelity, the simulation's "
                                   "status, its verdict and whether the stored record is whole.")
    s.add_argument("file")
    s.add_argument("--run-id", default=None, help="also print this run's summary")
    s.set_defaults(func=cmd_show)

    pl = sub.add_parser("plot", help="PNG figures of stored runs",
                        description="Write |v|, P, Q, f figures per converter for runs in FILE.h5.")
    pl.add_argument("file")
    pl.add_argument("--run-id", default=None)
    pl.add_argument("--out-dir", default=None, help="default: FILE_figures/")
    pl.add_argument("--all", action="store_true",
                    help="also one figure per converter when a run has more than 8 converters")
    pl.set_defaults(func=cmd_plot)
    return p


def main(argv: list[str] | None = None) -> int:
    from .errors import InputError, Interrupted, PowerFlowError, SimulationError, StoreError
    from .routine.progress import watch_always

    parser = build_parser()
    args = parser.parse_args(argv)
    watch_always(True)  # runs in a worker thread: Ctrl-C stops a run at its next step
    try:
        code = args.func(args)
        sys.stdout.flush()  # a closed pipe shows here, not at interpreter exit
        return code
    except BrokenPipeError:  # e.g. `gridforming show runs.h5 | head -1`: the reader had enough
        _stdout_to_devnull()
        return EXIT_OK
    except Interrupted as exc:
        print(f"gridforming: {exc}", file=sys.stderr)
        return EXIT_INTERRUPTED
    except KeyboardInterrupt as exc:
        print(f"gridforming: {str(exc) or 'interrupted'}", file=sys.stderr)
        return EXIT_INTERRUPTED
    except SimulationError as exc:
        print(f"gridforming: simulation failed: {exc}", file=sys.stderr)
        return EXIT_SIM
    except (InputError, PowerFlowError) as exc:
        print(f"gridforming: error: {exc}", file=sys.stderr)
        return EXIT_INPUT
    except StoreError as exc:
        print(f"gridforming: store error: {exc}", file=sys.stderr)
        return EXIT_STORE


def _stdout_to_devnull() -> None:
    """Point stdout at /dev/null so that the interpreter's final flush into a closed pipe is silent."""
    import os

    try:
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        os.close(devnull)
    except (OSError, ValueError, AttributeError):  # no real file descriptor (e.g. captured)
        pass


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
