"""numba's ``njit`` for the models, with the compiled kernels cached per version of the sources.

Every model module takes ``njit`` from here, so the cache folder is set before numba compiles
anything, and importing the package or its exception tree (``sim.errors``) has no side effect.
"""

import hashlib
import os
import sys
from pathlib import Path


def _kernel_cache_dir() -> None:
    """Keep numba's compiled kernels per version of the model sources.

    numba keys a cached kernel on the file that defines it, not on the functions it calls from
    other modules: after an edit of ``sim/vehicle.py`` alone, the kernels of ``sim/kernels.py``
    would run the old vehicle. A cache folder named by a hash of every ``sim`` source cannot.
    """
    if "NUMBA_CACHE_DIR" in os.environ:
        return
    here = Path(__file__).parent
    digest = hashlib.sha256()
    for path in sorted(here.glob("*.py")):
        digest.update(path.name.encode() + b"\0" + path.read_bytes())
    cache = here / "__pycache__" / f"numba-{digest.hexdigest()[:16]}"
    try:
        cache.mkdir(parents=True, exist_ok=True)
    except OSError:
        return  # read-only install: numba's own default applies
    if os.access(cache, os.W_OK):
        os.environ["NUMBA_CACHE_DIR"] = str(cache)
        config = sys.modules.get("numba.core.config")
        if config is not None:  # numba imported first: it has read the environment already
            config.CACHE_DIR = str(cache)  # type: ignore[attr-defined]


_kernel_cache_dir()

from numba import njit  # noqa: E402  (after the cache folder is set)

__all__ = ["njit"]
