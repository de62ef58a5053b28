"""Reading runs back: :func:`open_run` (bit-identical) and :func:`list_runs` (one summary row per run)."""

from __future__ import annotations

import os
from typing import Any

import h5py

from ..case import Case
from ..errors import StoreError
from ..results import Run
from .codec import _read_value, json_loads
from .files import _JSON_FIELDS, _complete_ids, _group_run_id, _is_complete, _open_store, _run_groups


def _attr_str(g: h5py.Group, name: str, default: str = "") -> str:
    val = g.attrs.get(name, default)
    return val.decode() if isinstance(val, bytes) else str(val)


def _read_run(g: h5py.Group, shown: str) -> Run:
    rid = _attr_str(g, "run_id")
    try:
        js = {name: json_loads(_attr_str(g, f"{name}_json"))
              for name in (*_JSON_FIELDS, "case_meta")}
        case = Case.from_dict(_read_value(g["case"]))
        case.meta = js.pop("case_meta")
        return Run(
            run_id=rid,
            case=case,
            t=_read_value(g["t"]),
            x=_read_value(g["x"]),
            signals=_read_value(g["signals"]),
            state_names=_read_value(g["state_names"]),
            state_units=_read_value(g["state_units"]),
            signal_names=_read_value(g["signal_names"]),
            signal_units=_read_value(g["signal_units"]),
            params=_read_value(g["params"]),
            wall_time_s=float(g.attrs["wall_time_s"]),
            status=_attr_str(g, "status"),
            message=_attr_str(g, "message"),
            **js,
        )
    except (KeyError, ValueError, TypeError, OSError) as exc:
        raise StoreError(f'run "{rid}" in {shown} is damaged: {exc}') from exc


def open_run(path: str | os.PathLike, run_id: str | None = None) -> Run:
    """Read back the run ``run_id`` exactly as written.

    ``run_id=None`` is allowed when the store holds exactly one complete run.
    """
    shown = os.fspath(path)
    with _open_store(shown, "r") as f:
        ids = _complete_ids(f)
        if run_id is None:
            if not ids:
                raise StoreError(f"{shown} holds no complete run")
            if len(ids) > 1:
                raise StoreError(f"{shown} holds {len(ids)} complete runs; give run_id "
                                 f"(available: {', '.join(ids)})")
            run_id = ids[0]
        if run_id not in ids:
            if any(_group_run_id(n, g) == run_id for n, g in _run_groups(f)):
                raise StoreError(f'run "{run_id}" in {shown} is incomplete (its write was '
                                 "interrupted) and cannot be opened")
            listed = ", ".join(ids) if ids else "none"
            raise StoreError(f'no run "{run_id}" in {shown} (available: {listed})')
        return _read_run(f["runs"][run_id], shown)


def list_runs(path: str | os.PathLike) -> list[dict]:
    """One dict per run group, in write order.

    Keys: ``run_id``, ``case``, ``status`` (of the simulation: "complete", "failed" or
    "interrupted"), ``n_samples``, ``t_end`` (s, NaN when empty), ``created`` (ISO 8601),
    ``complete`` (of the stored record: False for runs whose write was interrupted),
    ``wall_time_s``, ``version``, ``git_commit``, ``controllers`` (one name per converter),
    ``fidelity`` (one per converter, [] when not recorded), ``verdict`` and ``verdict_reason``
    ("" when the run was not judged).
    """
    shown = os.fspath(path)
    rows = []
    with _open_store(shown, "r") as f:
        for name, g in _run_groups(f):
            t = g.get("t")
            n = int(t.shape[0]) if isinstance(t, h5py.Dataset) and t.ndim == 1 else 0
            complete = _is_complete(name, g)
            rows.append({
                "run_id": _group_run_id(name, g),
                "case": _attr_str(g, "case_name"),
                "status": _attr_str(g, "status"),
                "n_samples": n,
                "t_end": float(t[n - 1]) if n and complete else float("nan"),
                "created": _attr_str(g, "created"),
                "complete": complete,
                "wall_time_s": float(g.attrs.get("wall_time_s", float("nan"))),
                "version": _attr_str(g, "gridforming_version"),
                "git_commit": _attr_str(g, "git_commit"),
                **_listed_fields(g),
            })
    return rows


def _listed_fields(g: h5py.Group) -> dict:
    """Controllers, fidelity and verdict of a run group (empty when missing or unreadable)."""
    def js(name: str, default: Any) -> Any:
        try:
            return json_loads(_attr_str(g, f"{name}_json"))
        except (ValueError, TypeError):
            return default

    meta = js("meta", {})
    meta = meta if isinstance(meta, dict) else {}
    ctrl = js("controllers", [])
    fid = meta.get("fidelity", [])
    return {"controllers": [str(c) for c in ctrl] if isinstance(ctrl, list | tuple) else [],
            "fidelity": [str(x) for x in fid] if isinstance(fid, list | tuple) else [str(fid)],
            "verdict": str(meta.get("verdict") or ""),
            "verdict_reason": str(meta.get("verdict_reason") or "")}
