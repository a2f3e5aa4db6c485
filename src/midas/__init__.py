"""MIDAS: interaction-aware decision making in urban driving.

The package is layered; each layer imports only the ones before it (``errors``, ``io``,
``names``, the project's names in one place, ``validate``, strict checks of user values, and
``provenance``, versions and commit, serve all): ``roads`` ← ``sim`` ← ``planners`` ←
``scenarios`` ← ``viz`` ← ``envs`` ← ``evaluate`` ← ``learn`` ← ``bench`` ← ``reproduce`` ←
``cli``.
``tests/test_layering.py`` checks it, and that the imports have no cycle.
"""

__version__ = "0.1.0"
