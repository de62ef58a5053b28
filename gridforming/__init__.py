"""gridforming: simulate networks of grid-forming converters.

Flat public API::

    import gridforming as gf
    case = gf.load_case("paper-smib")     # or gf.from_pandapower, gf.from_networkx, gf.mesh
    run = gf.simulate(case, controller="ph-lvoc",
                      params={"alpha_kVMW": 0.04, "eta": 1.4, "k": 1.17},
                      t_end=4.0, events=[gf.SetPoint(1.0, "vsc", p_mw=2.5, q_mvar=0.0)])
    run.signal("P", converter="vsc"); run.to_pandas(); run.save("runs.h5")
    gf.open_run("runs.h5", run.run_id)
"""

from __future__ import annotations

__version__ = "0.1.0"

from ._numba_cache import ensure_consistent as _ensure_cache  # noqa: E402

_ensure_cache()

from .case import Case, CaseBuilder, Dispatch, NegativeImpedanceWarning  # noqa: E402
from .cases import list_cases, load_case, mesh  # noqa: E402
from .controllers import CONTROLLERS  # noqa: E402
from .errors import (  # noqa: E402
    GridformingError,
    InputError,
    PowerFlowError,
    SimulationError,
    StoreError,
)
from .events import (  # noqa: E402
    BranchReclose,
    BranchTrip,
    BusFault,
    ConverterTrip,
    GridFrequencyStep,
    GridPhaseJump,
    GridSag,
    LoadChange,
    SetPoint,
    parse_event,
)
from .network.powerflow import dispatch, solve_powerflow  # noqa: E402
from .results import Run  # noqa: E402
from .routine import Model, prepare  # noqa: E402
from .simulate import simulate  # noqa: E402
from .smallsignal import eigen, linearize, plot_eigenvalues, small_signal  # noqa: E402
from .system import System  # noqa: E402


def from_pandapower(net, converters=None, **kwargs) -> Case:
    """Case from a pandapower net (see :mod:`gridforming.importers.pandapower`)."""
    from .importers.pandapower import from_pandapower as _f

    return _f(net, converters=converters, **kwargs)


def from_pandapower_case(net_or_name, **kwargs) -> Case:
    """A load-flow case (a pandapower.networks name such as "case39", or a net) with every
    synchronous generator a grid-forming converter, dispatched by the platform's power flow
    (see :func:`gridforming.importers.pandapower.from_pandapower_case`)."""
    from .importers.pandapower import from_pandapower_case as _f

    return _f(net_or_name, **kwargs)


def from_networkx(G, **kwargs) -> Case:
    """Case from a networkx graph (see :mod:`gridforming.importers.networkx`)."""
    from .importers.networkx import from_networkx as _f

    return _f(G, **kwargs)


def open_run(path, run_id: str | None = None) -> Run:
    """Read back a run written by :meth:`Run.save` (see :mod:`gridforming.store`)."""
    from .store import open_run as _o

    return _o(path, run_id)


def __getattr__(name: str):
    """Subpackages imported on first use: ``gf.fleet``, ``gf.compare``, ``gf.metrics``."""
    if name in ("fleet", "compare", "metrics", "analysis"):
        import importlib

        return importlib.import_module(f".{name}", __name__)
    raise AttributeError(f"module 'gridforming' has no attribute {name!r}")


def open_fleet(path):
    """A fleet file for reading (see :mod:`gridforming.fleet`)."""
    from .fleet import open_fleet as _o

    return _o(path)


def list_runs(path) -> list[dict]:
    from .store import list_runs as _l

    return _l(path)


__all__ = [
    "Case", "CaseBuilder", "Dispatch", "list_cases", "load_case", "mesh", "CONTROLLERS",
    "GridformingError", "InputError", "PowerFlowError", "SimulationError", "StoreError",
    "BranchReclose", "BranchTrip", "BusFault", "ConverterTrip", "GridFrequencyStep",
    "GridPhaseJump", "GridSag", "LoadChange", "SetPoint", "parse_event", "dispatch",
    "solve_powerflow", "Run", "simulate", "System", "from_pandapower", "from_networkx",
    "from_pandapower_case", "NegativeImpedanceWarning",
    "open_run", "list_runs", "__version__", "linearize", "eigen", "small_signal",
    "plot_eigenvalues", "Model", "prepare", "open_fleet",
]
