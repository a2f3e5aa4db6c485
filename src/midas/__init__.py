"""MIDAS: interaction-aware decision making in urban driving.

The package is layered; each layer imports only the ones before it (``errors``, ``io``,
``names``, the project's names in one place, ``validate``, strict checks of user values, and
``provenance``, versions and commit, serve all): ``roads`` ← ``sim`` ← ``planners`` ←
``scenarios`` ← ``viz`` ← ``envs`` ← ``evaluate`` ← ``learn`` ← ``bench`` ← ``reproduce`` ←
``cli``.
``tests/test_layering.py`` checks it, and that the imports have no cycle.

Importing the package registers the Gymnasium env ids (``midas/Neighborhood-v0``) by name only:
it imports Gymnasium, not the simulator or torch (:mod:`midas.envs`). It also points Numba's
cache of compiled kernels at the user's cache directory (``~/.cache/midas/numba/KEY`` on Linux,
KEY a digest of the kernels' sources; ``NUMBA_CACHE_DIR`` overrides it), never the package's
own tree.
"""

from midas.io import use_user_numba_cache as _use_user_numba_cache

# Before any kernel is compiled: Numba's cache lives in the user's cache directory.
_use_user_numba_cache()

from midas.envs import register_envs as _register_envs  # noqa: E402

__version__ = "0.1.0"

_register_envs()
