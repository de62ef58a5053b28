"""Parameter rows: which controller and fidelity every converter has, and its float row.

A converter's row holds its controller's columns (``C_*`` of the controller module, from
column 0) and the inner layer's (``inner.ICOL0 + I_*``).  Rows are runtime arrays handed to the
compiled kernels, so a parameter sweep changes values and never recompiles.  Controllers and
inner layer validate their own values (:class:`~gridforming.controllers.base.Param`); this
module only routes the user's ``params`` / ``converter_params`` to them and rejects names that
nobody declares.
"""

from __future__ import annotations

import numpy as np

from . import controllers as ctl
from . import inner
from .case import Case
from .errors import InputError


def assignment(case: Case, controller, fidelity) -> tuple[list[str], list[str], list]:
    """(controller name, fidelity, controller module) per converter, validated.

    ``controller`` / ``fidelity``: one name for all converters or {converter: name}
    (converters not listed get "ph-lvoc" / "ideal")."""
    names = case.converters.names
    nc = case.n_conv

    def per_converter(value, default, what):
        if isinstance(value, str):
            return [value] * nc
        if not isinstance(value, dict):
            raise InputError(f"{what} must be a name or a dict {{converter: name}}, got {value!r}")
        for cname in value:
            case.converter_index(cname)  # raises with the known names
        return [value.get(n, default) for n in names]

    assign = per_converter(controller, "ph-lvoc", "controller")
    fids = per_converter(fidelity, "ideal", "fidelity")
    for k, f in enumerate(fids):
        if f not in inner.FIDELITIES:
            raise InputError(f'converter "{names[k]}": fidelity must be one of '
                             f'{list(inner.FIDELITIES)}, got {f!r}')
    return assign, fids, _modules(assign)


def _modules(assign: list[str]) -> list:
    """The controller module of each converter (one registry lookup per distinct name)."""
    of = {a: ctl.get(a) for a in dict.fromkeys(assign)}
    return [of[a] for a in assign]


def check_names(case: Case, mods: list, params: dict, converter_params: dict) -> None:
    """Reject parameter names that neither the converters' controllers nor the inner layer
    declare (a misspelt name never passes silently)."""
    names = case.converters.names
    for cname in converter_params:
        if cname not in names:
            case.converter_index(cname)  # raises with the known names
    used = set(mods)
    for pname in params:
        if pname in inner.NAMES:
            continue
        if not any(pname in {p.name for p in m.PARAMS} for m in used):
            known = sorted({p.name for m in used for p in m.PARAMS} | inner.NAMES)
            raise InputError(f'unknown parameter "{pname}" for controller(s) '
                             f'{sorted({m.NAME for m in used})} (known: {", ".join(known)})')
    for cname, cp in converter_params.items():
        m = mods[names.index(cname)]
        for pname in cp:
            if pname not in {p.name for p in m.PARAMS} and pname not in inner.NAMES:
                known = [p.name for p in m.PARAMS] + sorted(inner.NAMES)
                raise InputError(f'converter "{cname}": unknown parameter "{pname}" for '
                                 f'{m.NAME} (known: {", ".join(known)})')


def param_rows(case: Case, assign: list[str], fids: list[str], params: dict,
               converter_params: dict) -> tuple[np.ndarray, np.ndarray, bool]:
    """(P, inner mode per converter, whether any controller needs the network adjoint).

    One ``setup`` call per (controller, fidelity, override set); the dispatch fills the
    set-points a user did not give."""
    names = case.converters.names
    nc = case.n_conv
    mods = _modules(assign)
    check_names(case, mods, params, converter_params)
    scale = case.conv_scale()
    disp = case.dispatch
    P = np.zeros((nc, inner.ICOL0 + inner.NI))
    modes = np.zeros(nc, np.int64)
    adj = False
    groups: dict = {}
    override = [n if n in converter_params else None for n in names] if converter_params else [None] * nc
    for k, key in enumerate(zip(assign, fids, override)):
        groups.setdefault(key, []).append(k)
    for (cname, fid, override), ks in groups.items():
        m = ctl.get(cname)
        idx = np.asarray(ks, dtype=np.int64)
        own = {p.name for p in m.PARAMS}
        merged = {**params, **(converter_params[override] if override is not None else {})}
        vals = {pn: pv for pn, pv in merged.items() if pn in own}
        ivals = {pn: pv for pn, pv in merged.items() if pn in inner.NAMES}
        if m.NCOL > inner.ICOL0:
            raise RuntimeError(f"controller {m.NAME}: NCOL {m.NCOL} > inner.ICOL0")
        mode = inner.mode_of(fid, m, inner.validated(inner.PARAMS, ivals, names[ks[0]])["limiter"])
        rows = m.setup(case, idx, vals, disp.s_conv[idx] * scale[idx], disp.v_conv[idx])
        irows = inner.setup(case, idx, ivals, mode, len(m.STATES), disp.v_conv[idx])
        if mode in (inner.M_LC, inner.M_LC_CUR):
            rows = ctl.filter_setup(m, rows, irows[:, inner.I_BF])
        P[idx, : rows.shape[1]] = rows
        P[idx, inner.ICOL0:] = irows
        modes[idx] = mode
        needs = ctl.needs_adjoint(m, rows[0])
        if needs and mode != inner.M_IDEAL:
            raise InputError(f'converter "{names[ks[0]]}": the `network` gradient mode is available '
                             f"at the ideal fidelity without limiter only, got fidelity {fid!r}")
        adj = adj or needs
    return P, modes, adj
