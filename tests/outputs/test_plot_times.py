"""The overview's battery panel takes its time axis at once: the same numbers and the same local
labels as matplotlib's own, stamp-by-stamp conversion of the zone-aware times."""

from __future__ import annotations

import numpy as np
import pandas as pd

from raccoonsim.outputs.plots import _date_axis, pyplot


def test_the_fast_time_axis_is_matplotlib_s_own():
    from matplotlib import dates

    plt = pyplot()
    # across a daylight-saving change, at one-minute steps
    times = pd.Series(pd.date_range("2026-03-07 12:00", periods=3000, freq="min", tz="America/Los_Angeles"))
    fig, (a, b) = plt.subplots(2, 1)
    try:
        a.plot(times, np.arange(len(times)))
        fast = _date_axis(b, times)
        b.plot(fast, np.arange(len(times)))
        assert np.array_equal(a.lines[0].get_xdata(orig=False), b.lines[0].get_xdata(orig=False))
        assert np.array_equal(dates.date2num(fast), dates.date2num(times))
        assert a.xaxis.get_units() == b.xaxis.get_units() and str(b.xaxis.get_units()) == "America/Los_Angeles"
        fig.canvas.draw()
        assert [t.get_text() for t in a.get_xticklabels()] == [t.get_text() for t in b.get_xticklabels()]
        assert a.get_xlim() == b.get_xlim()
    finally:
        plt.close(fig)
