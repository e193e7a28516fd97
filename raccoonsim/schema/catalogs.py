"""Catalogues the schema validates names against (read from pvlib, no model of ours)."""

from __future__ import annotations

import functools

import pandas as pd


@functools.lru_cache(maxsize=1)
def cec_database() -> pd.DataFrame:
    """pvlib's CEC module database (``pvlib.pvsystem.retrieve_sam("CECMod")``), read once."""
    import pvlib

    return pvlib.pvsystem.retrieve_sam("CECMod")


@functools.lru_cache(maxsize=1)
def cec_module_names() -> frozenset[str]:
    """The module names of :func:`cec_database` (``panel.cec_module`` must be one)."""
    return frozenset(cec_database().columns)
