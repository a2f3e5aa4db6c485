"""MIDAS: interaction-aware decision making in urban driving.

The package is layered; each layer imports only the ones before it:
``roads`` ← ``sim`` ← ``planners`` ← ``scenarios`` ← ``envs``/``viz`` ← ``cli``.
"""

__version__ = "0.1.0"
