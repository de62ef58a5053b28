"""Events (docs/model.md 5): data records applied at a time; integration restarts at each.

Each event is a frozen dataclass with ``t`` (s) and element names.  The
simulation driver calls :meth:`Event.expand` (a sag with a duration becomes
two primitive changes) and :meth:`Event.apply` on an :class:`EventContext`.
Units: set-points in pu on the converter rating (or ``p_mw``/``q_mvar``),
grid magnitudes in pu of the source's pre-event voltage, angles in degrees,
fault impedances in pu on the system base.

Text form (CLI ``--event``): ``KIND@T[:key=value,...]``, e.g.
``setpoint@1.0:converter=vsc,P=0.4167,Q=0``, ``sag@0.5:residual=0.2,duration=0.2``,
``phase@0.5:deg=15``, ``freq@1:df=0.2``, ``load@1:load=L3,scale=1.2``,
``trip@1:branch=l7``, ``reclose@1.2:branch=l7``,
``fault@1:bus=5,r=0,x=0.001,duration=0.15``, ``convtrip@2:converter=c3``.
The kinds are those of :data:`KINDS`.  The element a kind acts on must be named (a set-point
its ``converter``, a fault its ``bus``, a trip or reclose its ``branch``, a converter trip its
``converter``); a set-point for every converter is written ``converter=*`` (in Python:
``SetPoint(t, converter=None, ...)``).  A field may be given once.

Stored runs list the primitives the events expand into, e.g. a fault as two ``fault_shunt``
records (``FaultShunt``: the fault admittance on, then off; a generic ``bus_shunt`` is a
``BusShunt``).
"""

from __future__ import annotations

import functools
from dataclasses import asdict, dataclass, fields

import numpy as np

from . import controllers as ctl
from .errors import InputError

_PLAIN = (bool, int, float, complex, str)  # field values to_dict keeps as they are


@functools.cache
def _field_names(cls) -> tuple[str, ...]:
    return tuple(f.name for f in fields(cls))


class EventContext:
    """What an event may change: network state and controller parameter rows.

    ``refactor`` is set when the network topology/admittances changed.
    """

    def __init__(self, system, x: np.ndarray, t: float):
        self.system = system
        self.case = system.case
        self.x = x
        self.t = t
        self.net_state = system.net_state.copy()
        self._P = None
        self.refactor = False

    @property
    def P(self) -> np.ndarray:
        """The parameter rows the events may change (the system's, copied at first use)."""
        if self._P is None:
            self._P = self.system.P.copy()
        return self._P

    def new_params(self) -> np.ndarray | None:
        """The parameter rows after the events, or None when no event changed them."""
        P = self._P
        return None if P is None or np.array_equal(P, self.system.P) else P

    def _src(self, source):
        if len(self.case.sources) == 0:
            raise InputError(f"event at t = {self.t:g} s: the case has no grid source")
        return 0 if source is None else self.case.source_index(source)


@dataclass(frozen=True)
class Event:
    t: float

    kind = "event"

    def expand(self) -> list:
        return [self]

    def apply(self, ctx: EventContext) -> None:
        raise NotImplementedError

    def check(self, case) -> None:
        """Validate element names against the case (raises InputError)."""

    def to_dict(self) -> dict:
        d = {"kind": self.kind}
        for name in _field_names(type(self)):
            v = getattr(self, name)
            if v is not None and type(v) not in _PLAIN:
                return {"kind": self.kind, **asdict(self)}  # nested values: asdict's deep copy
            d[name] = v
        return d

    def describe(self) -> str:
        body = ", ".join(f"{f.name}={getattr(self, f.name)}" for f in fields(self)
                         if f.name != "t" and getattr(self, f.name) is not None)
        return f"{self.kind}@{self.t:g}s {body}"


@dataclass(frozen=True)
class SetPoint(Event):
    """Set-point change of one converter, or of every converter if ``converter`` is None
    (in the text form ``converter=*``: there the converter must be named).

    P, Q in pu on the converter rating (or p_mw, q_mvar: not both P and p_mw, nor both Q and
    q_mvar); V the new voltage reference (for PH-LVOC rho_ref; if omitted after a P/Q change,
    the controller computes its new high-voltage rho_ref from its local model).  At least one
    of them must be given.  With ``converter=None``, P and Q (pu) are on each converter's own
    rating, p_mw and q_mvar the same MW/Mvar for each converter.
    """

    converter: str | None = None
    P: float | None = None
    Q: float | None = None
    V: float | None = None
    p_mw: float | None = None
    q_mvar: float | None = None
    kind = "setpoint"

    def check(self, case):
        if self.converter is not None:
            _need(self, "converter")
            case.converter_index(self.converter)
        given = [nm for nm in ("P", "Q", "V", "p_mw", "q_mvar") if getattr(self, nm) is not None]
        if not given:
            raise InputError(f"setpoint event at t = {self.t:g} s: no set-point given "
                             "(give P, Q, V, p_mw or q_mvar)")
        for pu, phys in (("P", "p_mw"), ("Q", "q_mvar")):
            if pu in given and phys in given:
                raise InputError(f"setpoint event at t = {self.t:g} s: give {pu} (pu) or {phys}, "
                                 "not both")
        for nm in ("P", "Q", "V", "p_mw", "q_mvar"):
            val = getattr(self, nm)
            if val is not None and not np.isfinite(val):
                raise InputError(f'setpoint event at t = {self.t:g} s: {nm} must be finite, got {val}')
        if self.V is not None and self.V <= 0:
            raise InputError(f"setpoint event at t = {self.t:g} s: V must be > 0, got {self.V}")

    def apply(self, ctx):
        sys_ = ctx.system
        cv = ctx.case.converters
        ks = range(ctx.case.n_conv) if self.converter is None else [ctx.case.converter_index(
            self.converter)]
        v, i, _, _ = sys_.ports(ctx.t, ctx.x)
        for k in ks:
            P = self.P if self.p_mw is None else self.p_mw / cv.s_mva[k]
            Q = self.Q if self.q_mvar is None else self.q_mvar / cv.s_mva[k]
            mod = sys_.modules[k]
            u = v[k] - ctl.model_impedance(mod, ctx.P[k, : mod.NCOL], cv.z[k]) * i[k]
            row = mod.setpoint(ctx.P[k, : mod.NCOL], P=P, Q=Q, V=self.V, u=u)
            if not np.all(np.isfinite(row)):
                raise InputError(
                    f'converter "{cv.names[k]}": no operating point satisfies the set-point '
                    f"P={P}, Q={Q} pu at t = {self.t:g} s (measured |u| = {abs(u):.4f} pu)")
            ctx.P[k, : mod.NCOL] = row


@dataclass(frozen=True)
class SourceMagnitude(Event):
    """Set a grid source's magnitude factor (1 = its dispatch voltage)."""

    mag: float = 1.0
    source: str | None = None
    kind = "source_magnitude"

    def check(self, case):
        if len(case.sources) == 0:
            raise InputError(f"{self.kind} event at t = {self.t:g} s: the case has no grid source")
        if self.source is not None:
            case.source_index(self.source)
        if not (np.isfinite(self.mag) and self.mag >= 0):
            raise InputError(f"{self.kind} event at t = {self.t:g} s: magnitude must be >= 0, "
                             f"got {self.mag}")

    def apply(self, ctx):
        ctx.net_state.src_mag[ctx._src(self.source)] = self.mag


@dataclass(frozen=True)
class GridSag(Event):
    """Grid voltage sag lasting ``duration`` s; give ``residual`` (pu left) or ``depth`` (pu lost)."""

    duration: float = 0.2
    residual: float | None = None
    depth: float | None = None
    source: str | None = None
    kind = "sag"

    def _mag(self) -> float:
        if (self.residual is None) == (self.depth is None):
            raise InputError(f"sag event at t = {self.t:g} s: give exactly one of residual or depth")
        return self.residual if self.residual is not None else 1.0 - self.depth

    def check(self, case):
        self._mag()
        if self.residual is not None and not (np.isfinite(self.residual) and 0 <= self.residual < 1):
            raise InputError(f"sag event at t = {self.t:g} s: residual must be in [0, 1) pu "
                             f"(a sag; 1 or more is no sag or a swell), got {self.residual}")
        if self.depth is not None and not (np.isfinite(self.depth) and 0 < self.depth <= 1):
            raise InputError(f"sag event at t = {self.t:g} s: depth must be in (0, 1] pu, "
                             f"got {self.depth}")
        m = self._mag()
        if not (np.isfinite(self.duration) and self.duration > 0):
            raise InputError(f"sag event at t = {self.t:g} s: duration must be > 0, "
                             f"got {self.duration}")
        SourceMagnitude(self.t, m, self.source).check(case)

    def expand(self):
        return [SourceMagnitude(self.t, self._mag(), self.source),
                SourceMagnitude(self.t + self.duration, 1.0, self.source)]


@dataclass(frozen=True)
class GridPhaseJump(Event):
    """Grid voltage phase jump of ``deg`` degrees."""

    deg: float = 0.0
    source: str | None = None
    kind = "phase"

    def check(self, case):
        SourceMagnitude(self.t, 1.0, self.source).check(case)
        if not np.isfinite(self.deg):
            raise InputError(f"phase event at t = {self.t:g} s: deg must be finite, got {self.deg}")

    def apply(self, ctx):
        ctx.net_state.src_phase[ctx._src(self.source)] += np.deg2rad(self.deg)


@dataclass(frozen=True)
class GridFrequencyStep(Event):
    """Grid frequency step: the source rotates at f0 + ``df`` Hz from ``t`` on."""

    df: float = 0.0
    source: str | None = None
    kind = "freq"

    def check(self, case):
        SourceMagnitude(self.t, 1.0, self.source).check(case)
        if not np.isfinite(self.df):
            raise InputError(f"freq event at t = {self.t:g} s: df must be finite, got {self.df}")

    def apply(self, ctx):
        s = ctx._src(self.source)
        ns = ctx.net_state
        ns.src_phase[s] += ns.src_dw[s] * (self.t - ns.src_t_ref[s])
        ns.src_t_ref[s] = self.t
        ns.src_dw[s] = 2 * np.pi * self.df


@dataclass(frozen=True)
class LoadChange(Event):
    """Change a load (constant impedance): ``scale`` its dispatch power, or set p_mw/q_mvar.

    ``load=None`` scales every load.
    """

    load: str | None = None
    scale: float | None = None
    p_mw: float | None = None
    q_mvar: float | None = None
    kind = "load"

    def check(self, case):
        if len(case.loads) == 0:
            raise InputError(f"load event at t = {self.t:g} s: the case has no loads")
        if self.load is not None:
            case.load_index(self.load)
        if self.scale is None and self.p_mw is None and self.q_mvar is None:
            raise InputError(f"load event at t = {self.t:g} s: give scale or p_mw/q_mvar")
        if self.scale is not None and (self.p_mw is not None or self.q_mvar is not None):
            raise InputError(f"load event at t = {self.t:g} s: give scale or p_mw/q_mvar, not both")
        for nm in ("scale", "p_mw", "q_mvar"):
            val = getattr(self, nm)
            if val is not None and not np.isfinite(val):
                raise InputError(f"load event at t = {self.t:g} s: {nm} must be finite, got {val}")
        if self.scale is not None and self.scale < 0:
            raise InputError(f"load event at t = {self.t:g} s: scale must be >= 0, got {self.scale}")

    def apply(self, ctx):
        case = ctx.case
        ld = case.loads
        if self.load is None:
            idx, b, mag2, unique = _all_loads(case)
        else:
            idx = np.array([case.load_index(self.load)])
            (b, mag2), unique = _load_v2(case, idx), True
        cur = ctx.system.load_state
        s_old = cur[idx]
        if self.scale is not None:
            s_new = ld.s[idx] * self.scale
        else:
            s_new = s_old.copy()
            if self.p_mw is not None:
                s_new.real = self.p_mw / case.s_base_mva
            if self.q_mvar is not None:
                s_new.imag = self.q_mvar / case.s_base_mva
        dy = np.conj(s_new - s_old) / mag2
        if unique:  # one load per bus: one addition per bus
            ctx.net_state.bus_shunt[b] += dy
        else:  # added in load order (np.add.at is unbuffered): as the load-by-load update
            np.add.at(ctx.net_state.bus_shunt, b, dy)
        cur[idx] = s_new
        ctx.refactor = True


def _load_v2(case, idx: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The buses of loads ``idx`` and |v|^2 there at the dispatch, rounded as abs(v) ** 2 of one
    load at a time (hypot, pow)."""
    b = case.loads.bus[idx]
    v = case.dispatch.v_bus[b]
    return b, np.power(np.hypot(v.real, v.imag), np.full(len(b), 2.0))


def _all_loads(case) -> tuple[np.ndarray, np.ndarray, np.ndarray, bool]:
    """(every load's index, bus, |v|^2, whether no two loads share a bus), kept on the case while
    its loads and dispatch stay."""
    hit = case.__dict__.get("_all_loads")
    if hit is None or hit[0] is not case.loads or hit[1] is not case.dispatch:
        idx = np.arange(len(case.loads))
        b, mag2 = _load_v2(case, idx)
        for a in (idx, b, mag2):
            a.setflags(write=False)
        hit = (case.loads, case.dispatch, idx, b, mag2, len(np.unique(b)) == len(b))
        case.__dict__["_all_loads"] = hit
    return hit[2:]


@dataclass(frozen=True)
class BranchTrip(Event):
    """Open a branch; reclose it after ``reclose_after`` s if given."""

    branch: str = ""
    reclose_after: float | None = None
    kind = "trip"

    def check(self, case):
        _need(self, "branch")
        case.branch_index(self.branch)
        if self.reclose_after is not None and not (np.isfinite(self.reclose_after)
                                                   and self.reclose_after > 0):
            raise InputError(f"trip event at t = {self.t:g} s: reclose_after must be > 0 and "
                             f"finite, got {self.reclose_after}")

    def expand(self):
        out = [BranchSwitch(self.t, self.branch, False)]
        if self.reclose_after is not None:
            out.append(BranchSwitch(self.t + self.reclose_after, self.branch, True))
        return out


@dataclass(frozen=True)
class BranchReclose(Event):
    branch: str = ""
    kind = "reclose"

    def check(self, case):
        _need(self, "branch")
        case.branch_index(self.branch)

    def expand(self):
        return [BranchSwitch(self.t, self.branch, True)]


@dataclass(frozen=True)
class BranchSwitch(Event):
    branch: str = ""
    closed: bool = True
    kind = "branch_switch"

    def check(self, case):
        _need(self, "branch")
        case.branch_index(self.branch)

    def apply(self, ctx):
        ctx.net_state.branch_on[ctx.case.branch_index(self.branch)] = self.closed
        ctx.refactor = True


@dataclass(frozen=True)
class BusFault(Event):
    """Shunt fault z_f = r + jx (pu, system base) at ``bus``, cleared after ``duration`` s."""

    bus: str = ""
    r: float = 0.0
    x: float = 1e-3
    duration: float = 0.15
    kind = "fault"

    def check(self, case):
        _need(self, "bus")
        k = case.bus_index(self.bus)
        src = case.sources
        held = [nm for nm, b, z in zip(src.names, src.bus, src.z) if b == k and z == 0]
        if held:
            raise InputError(f'fault event at t = {self.t:g} s: bus "{self.bus}" is held by the ideal '
                             f'source "{held[0]}" (z = 0: its voltage is fixed), a fault there has no '
                             "effect; fault another bus or give the source an impedance")
        if not (np.isfinite(self.r) and np.isfinite(self.x)) or self.r < 0:
            raise InputError(f'fault event at bus "{self.bus}": r must be >= 0 and finite, '
                             f"got r={self.r}, x={self.x}")
        if self.r == 0 and self.x == 0:
            raise InputError(f'fault event at bus "{self.bus}": fault impedance must be nonzero '
                             "(use e.g. x=1e-4 for a bolted fault)")
        if not (np.isfinite(self.duration) and self.duration > 0):
            raise InputError(f'fault event at bus "{self.bus}": duration must be > 0, '
                             f"got {self.duration}")

    def expand(self):
        y = 1.0 / complex(self.r, self.x)
        return [FaultShunt(self.t, self.bus, y.real, y.imag),
                FaultShunt(self.t + self.duration, self.bus, -y.real, -y.imag)]


@dataclass(frozen=True)
class BusShunt(Event):
    bus: str = ""
    g: float = 0.0
    b: float = 0.0
    kind = "bus_shunt"

    def check(self, case):
        _need(self, "bus")
        case.bus_index(self.bus)

    def apply(self, ctx):
        ctx.net_state.bus_shunt[ctx.case.bus_index(self.bus)] += complex(self.g, self.b)
        ctx.refactor = True


@dataclass(frozen=True)
class FaultShunt(BusShunt):
    """Adds g + jb to a bus's fault admittance (NetworkState.fault_y; BusFault's primitive).  The
    algebraic network treats it as a shunt; the dynamic network as an RL element r + jx = 1/y to
    ground with its own current state (an inductor, not a static susceptance)."""

    kind = "fault_shunt"

    def apply(self, ctx):
        k = ctx.case.bus_index(self.bus)
        old = ctx.net_state.fault_y[k]
        dy = complex(self.g, self.b)
        y = old + dy
        if abs(y) <= 1e-12 * (abs(old) + abs(dy)):
            y = 0j  # a cleared fault (round-off only): exactly zero, its element goes out of service
        ctx.net_state.fault_y[k] = y
        ctx.refactor = True


@dataclass(frozen=True)
class ConverterTrip(Event):
    """Disconnect a converter: its current goes to zero, its states freeze."""

    converter: str = ""
    kind = "convtrip"

    def check(self, case):
        _need(self, "converter")
        case.converter_index(self.converter)

    def apply(self, ctx):
        ctx.net_state.conv_on[ctx.case.converter_index(self.converter)] = 0.0
        ctx.refactor = True


KINDS = {
    "setpoint": SetPoint, "sag": GridSag, "phase": GridPhaseJump, "freq": GridFrequencyStep,
    "load": LoadChange, "trip": BranchTrip, "reclose": BranchReclose, "fault": BusFault,
    "convtrip": ConverterTrip,
}
"""The user's event kinds (text form and docs/model.md 5).  The primitives they expand into
(``source_magnitude``, ``branch_switch``, ``bus_shunt``, ``fault_shunt``) are internal: they appear
in stored runs but are not written by hand."""

PRIMITIVES = {"source_magnitude": SourceMagnitude, "branch_switch": BranchSwitch,
              "bus_shunt": BusShunt, "fault_shunt": FaultShunt}

_REQUIRED = {"setpoint": "converter", "trip": "branch", "reclose": "branch", "fault": "bus",
             "convtrip": "converter"}
_NAMES = ("converter", "branch", "bus", "load", "source")


def _need(ev: Event, field: str) -> None:
    """InputError if the element name ``field`` of ``ev`` is missing (None or empty)."""
    if not getattr(ev, field):
        raise InputError(f"{ev.kind} event at t = {ev.t:g} s: field {field} missing "
                         f"(give {field}=NAME)")


def parse_event(spec: str) -> Event:
    """Parse ``KIND@T[:key=value,...]`` (see the module docstring)."""
    try:
        head, _, body = spec.partition(":")
        kind, _, tstr = head.partition("@")
        t = float(tstr)
    except (ValueError, AttributeError):
        raise InputError(f'event "{spec}": expected KIND@T[:key=value,...]') from None
    kind = kind.strip().lower()
    if kind not in KINDS:
        raise InputError(f'event "{spec}": unknown kind "{kind}" (known: {", ".join(KINDS)})')
    if not np.isfinite(t):
        raise InputError(f'event "{spec}": time must be a finite number of seconds, got {tstr.strip()}')
    cls = KINDS[kind]
    names = {f.name: f for f in fields(cls)}
    kw = {}
    for item in filter(None, (s.strip() for s in body.split(","))):
        key, eq, val = item.partition("=")
        key = key.strip()
        if not eq or key not in names or key == "t":
            raise InputError(f'event "{spec}": unknown field "{key}" for {kind} '
                             f'(known: {", ".join(n for n in names if n != "t")})')
        if key in kw:
            raise InputError(f'event "{spec}": field {key} given twice')
        val = val.strip()
        if key in _NAMES:
            if not val:
                raise InputError(f'event "{spec}": field {key} is empty (give {key}=NAME)')
            kw[key] = val
        else:
            try:
                kw[key] = float(val)
            except ValueError:
                raise InputError(f'event "{spec}": {key} must be a number, got "{val}"') from None
    need = _REQUIRED.get(kind)
    if need is not None and need not in kw:
        every = ", or converter=* for every converter" if kind == "setpoint" else ""
        raise InputError(f"{kind} event at t = {t:g} s: field {need} missing "
                         f"(give {need}=NAME{every})")
    if kind == "setpoint" and kw["converter"] == "*":
        kw["converter"] = None
    return cls(t, **kw)
