"""Figures of a run: |v|, P, Q and frequency per converter (PNG)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from .results import Run

MAX_LINES = 8


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def plot_run(run: Run, out_dir, *, unit: str = "phys", per_converter: bool | None = None) -> list[Path]:
    """Write PNG figures for ``run`` into ``out_dir``; return their paths.

    Up to 8 converters: one figure per converter (|v|, P, Q, f panels) and
    an overlay.  More: the overlay of 8 spread-out converters plus the
    min-max envelope over all converters.
    """
    plt = _plt()
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    names = run.converters
    nc = len(names)
    if per_converter is None:
        per_converter = nc <= MAX_LINES
    paths: list[Path] = []
    panels = (("v", "|v|"), ("P", "P"), ("Q", "Q"), ("f", "f"))
    units = {"v": "kV" if unit == "phys" else "pu", "P": "MW" if unit == "phys" else "pu",
             "Q": "Mvar" if unit == "phys" else "pu", "f": "Hz"}
    t = run.t
    shown = np.unique(np.linspace(0, nc - 1, min(nc, MAX_LINES)).round().astype(int))

    def draw(ax_list, ks, envelope):
        for ax, (sig, label) in zip(ax_list, panels):
            data = run.signal(sig, unit=unit)
            if envelope:
                ax.fill_between(t, data.min(axis=1), data.max(axis=1), color="0.85",
                                label=f"all {nc} (min-max)")
            for k in ks:
                ax.plot(t, data[:, k], lw=1.2, label=names[k])
            ax.set_ylabel(f"{label} [{units[sig]}]")
            ax.grid(True, alpha=0.3)
        ax_list[-1].set_xlabel("t [s]")
        ax_list[0].legend(loc="best", fontsize=7, ncol=2)

    fig, axs = plt.subplots(4, 1, figsize=(8, 9), sharex=True)
    draw(axs, shown, nc > MAX_LINES)
    fig.suptitle(f"{run.case.name}: {', '.join(sorted(set(run.controllers)))} ({run.run_id})",
                 fontsize=10)
    _mark_events(axs, run)
    fig.tight_layout()
    p = out / f"{run.run_id}_overview.png"
    fig.savefig(p, dpi=110)
    plt.close(fig)
    paths.append(p)
    if per_converter:
        for k in range(nc):
            fig, axs = plt.subplots(4, 1, figsize=(8, 9), sharex=True)
            draw(axs, [k], False)
            fig.suptitle(f"{run.case.name}: converter {names[k]} ({run.controllers[k]})", fontsize=10)
            _mark_events(axs, run)
            fig.tight_layout()
            p = out / f"{run.run_id}_{_safe(names[k])}.png"
            fig.savefig(p, dpi=110)
            plt.close(fig)
            paths.append(p)
    return paths


def _mark_events(axs, run: Run) -> None:
    times = sorted({float(e["t"]) for e in run.events if e.get("t", 0) > 0})
    for ax in axs:
        for te in times:
            ax.axvline(te, color="k", lw=0.6, ls=":", alpha=0.6)


def _safe(name: str) -> str:
    return "".join(c if c.isalnum() or c in "-_" else "_" for c in name)
