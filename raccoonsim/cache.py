"""Where the project's computed tables are cached (shading, sky view, P&O characteristics)."""

from __future__ import annotations

import os
from pathlib import Path


def cache_dir() -> Path | None:
    """Where shading tables are cached: ``RACCOONSIM_CACHE_DIR`` (``off``: nowhere) or the user cache."""
    env = os.environ.get("RACCOONSIM_CACHE_DIR")
    if env is not None:
        return None if env.strip().lower() in ("", "off", "0", "none") else Path(env)
    import platformdirs

    return Path(platformdirs.user_cache_dir("raccoonsim", appauthor=False))
