"""Catalogues the schema validates names against (read from pvlib, no model of ours)."""

from __future__ import annotations

import functools
import logging
from typing import Any

#: CEC single-diode parameters of modules not in pvlib's database, by name (the arguments of
#: ``pvlib.pvsystem.calcparams_cec``). ``PVWatts_v8_standard_CS1H_320MS``: the Canadian Solar
#: CS1H-320MS that PVWatts v8's "standard" module runs on, as the SAM Simulation Core sets it
#: (``ssc/cmod_pvwattsv8.cpp``: "parameters calculated by SAM version 2020.2.29 r3"; Vmp 35.8 V,
#: Imp 9.01 A, area 1.6864 m2); alpha_sc [A/K].
EXTRA_CEC_MODULES: dict[str, dict[str, float]] = {
    "PVWatts_v8_standard_CS1H_320MS": {"alpha_sc": 0.004755, "a_ref": 1.65916, "I_L_ref": 9.51393,
                                       "I_o_ref": 4.37813e-11, "R_sh_ref": 654.059, "R_s": 0.269953,
                                       "Adjust": 5.79586},
}


@functools.lru_cache(maxsize=1)
def cec_database() -> Any:
    """pvlib's CEC module database (``pvlib.pvsystem.retrieve_sam("CECMod")``, a DataFrame), read once."""
    import pvlib

    return pvlib.pvsystem.retrieve_sam("CECMod")


def _cec_csv_stat() -> list[Any]:
    """Where pvlib's CEC module file lies, its size and modification time (found without importing pvlib)."""
    import importlib.util
    from pathlib import Path

    spec = importlib.util.find_spec("pvlib")
    folders = list(spec.submodule_search_locations or []) if spec is not None else []
    for folder in folders:
        for csv in sorted((Path(folder) / "data").glob("sam-library-cec-modules-*.csv")):
            st = csv.stat()
            return [str(csv), st.st_size, st.st_mtime_ns]
    return []


@functools.lru_cache(maxsize=1)
def cec_module_names() -> frozenset[str]:
    """The module names of :func:`cec_database` and :data:`EXTRA_CEC_MODULES` (``panel.cec_module`` must be one).

    Cached on disk (:func:`raccoonsim.cache.cached_arrays`), keyed by pvlib's version and the
    database file's path, size and modification time: validating a scenario then reads ~20 kB
    instead of importing pvlib and parsing its 5 MB CSV.
    """
    import numpy as np

    from ..cache import cached_arrays, package_version

    def compute() -> dict[str, Any]:
        return {"names": np.array(sorted(cec_database().columns), dtype=str)}

    key = ["cec_module_names", package_version("pvlib"), _cec_csv_stat()]
    names = cached_arrays("cec-names", key, ("names",), compute, logging.getLogger(__name__))["names"]
    return frozenset(str(n) for n in names) | frozenset(EXTRA_CEC_MODULES)
