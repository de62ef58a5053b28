"""The run schedule's output grid and event records, against straightforward references."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

import gridforming as gf
from gridforming.routine import schedule


def reference_grid(t_end, dt_out, times):
    """The output grid by its definition: uniform samples up to t_end, those within 1e-9 dt_out
    of an event instant dropped, t_end appended if missing, the union with the event instants."""
    n = int(np.floor(t_end / dt_out + 1e-9))
    grid = np.arange(n + 1) * dt_out
    grid = grid[grid <= t_end]
    ev = np.asarray(times, float)
    if len(ev):
        grid = grid[~(np.abs(grid[:, None] - ev[None, :]).min(axis=1) <= 1e-9 * dt_out)]
    if not len(grid) or grid[-1] < t_end - 1e-12:
        grid = np.append(grid, t_end)
    grid = np.union1d(grid, ev)
    return grid[(grid >= 0) & (grid <= t_end)]


EDGES = [  # (t_end, dt_out, instants): a last uniform sample just beyond t_end, instants at
    # both ends, an instant within round-off of a sample, many instants (the numpy path)
    (0.01 * (200 - 5e-10), 0.01, []), (0.01 * (200 - 5e-10), 0.01, [1.0]), (1.0, 0.1, [0.0, 1.0]),
    (1.0, 0.1, [0.30000000000000004, 0.5]), (1.0, 1e-3, list(np.linspace(0.05, 0.95, 40))),
    (0.5, 0.2, [0.5]), (0.25, 1.0, [0.1]), (1.0, 1e-3, [0.0, 0.5, 1.0]),
    (1e-3 * (1000 - 5e-10), 1e-3, [0.2000000000000001])]


@pytest.mark.parametrize("t_end, dt_out, times", EDGES)
def test_output_grid_edges(t_end, dt_out, times):
    grid = schedule.output_grid(t_end, dt_out, 10, times)
    assert np.array_equal(grid, reference_grid(t_end, dt_out, times))
    assert grid[0] == 0.0 and abs(grid[-1] - t_end) <= 1e-12  # a run always ends with a sample


def test_a_run_ends_with_a_sample_at_t_end():
    """t_end a hair below a multiple of dt_out: the last sample is t_end, not one dt_out early."""
    case = gf.load_case("cigre-mv-der-island")
    t_end = 0.01 * (20 - 5e-10)
    run = gf.simulate(case, "dvoc", t_end=t_end, dt_out=0.01, progress=False)
    assert run.t[-1] == t_end and len(run.t) == 21


def test_output_grid_equals_its_definition():
    rng = np.random.default_rng(3)
    for _ in range(300):
        t_end = float(rng.choice([0.3, 1.0, 2.0, 2.0000001, rng.uniform(0.01, 3.0)]))
        dt_out = float(rng.choice([1e-3, 0.01, 0.07, rng.uniform(1e-3, 0.5)]))
        k = int(rng.integers(0, 4))
        ev = list(rng.uniform(0, t_end, k))
        if rng.random() < 0.5:  # instants on the grid, at its ends, and within round-off of a sample
            ev += [0.0, t_end, 3 * dt_out * (1 + 1e-12), 5 * dt_out][: int(rng.integers(1, 5))]
        times = sorted({e for e in ev if e <= t_end})
        got = schedule.output_grid(t_end, dt_out, 10, times)
        assert np.array_equal(got, reference_grid(t_end, dt_out, times)), (t_end, dt_out, times)
        assert got[0] == 0.0 and abs(got[-1] - t_end) <= 1e-12
        assert got.flags.writeable  # never the kept uniform grid itself
        got[:] = -1.0
        assert np.array_equal(schedule.output_grid(t_end, dt_out, 10, times),
                              reference_grid(t_end, dt_out, times))


@pytest.mark.parametrize("bad", [0.0, -1e-3, np.nan, True, "0.01", [0.01]])
def test_output_grid_rejects_a_bad_step(bad):
    with pytest.raises(gf.InputError, match="dt_out must be a number > 0"):
        schedule.output_grid(1.0, bad, 10, [])


def test_event_records_equal_dataclass_fields():
    events = [gf.LoadChange(0.1, scale=1.2), gf.LoadChange(0.2, load="x", p_mw=1.0),
              gf.SetPoint(0.3, "c1", P=0.5), gf.BusFault(0.4, "5", x=1e-3, duration=0.1),
              gf.GridPhaseJump(0.5, 15.0), gf.ConverterTrip(0.6, "c2"),
              gf.LoadChange(np.float64(0.7), scale=np.float64(0.9))]
    for e in events:
        for p in e.expand():
            d = p.to_dict()
            assert d == {"kind": p.kind, **dataclasses.asdict(p)}
            assert list(d) == ["kind"] + [f.name for f in dataclasses.fields(p)]


def test_prepared_network_state_is_read_only():
    """Runs start from the prepared network state without copying it: events work on a copy,
    and an in-place change of the prepared state fails loudly instead of leaking into runs."""
    case = gf.load_case("cigre-mv-der-island")
    model = gf.prepare(case, "dvoc")
    model.run(0.2, [gf.LoadChange(0.1, scale=1.3)], progress=False)
    model.run(0.2, [], progress=False)
    st = model.system.net_state
    with pytest.raises(ValueError, match="read-only"):
        st.bus_shunt[0] += 1.0
    ctx = gf.events.EventContext(model.system, model.system.x0, 0.0)
    assert ctx.new_params() is None  # the rows were not asked for
    ctx.P[0, 0] += 0.0
    assert ctx.new_params() is None  # asked for, unchanged
    ctx.P[0, 0] += 1.0
    assert ctx.new_params() is ctx.P
    ctx.net_state.bus_shunt[0] += 1.0  # the context's copy is writable
