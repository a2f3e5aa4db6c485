"""The paper's reported numbers (MIDAS, CoRL 2020), printed beside ours: Table 1 and Table 2.

Each value is (mean, std); time-to-finish in steps, rates in percent.
"""

from __future__ import annotations

Cell = tuple[float, float]

#: Table 1: planner → data set → metric → (mean, std).
TABLE1: dict[str, dict[str, dict[str, Cell]]] = {
    "oracle": {
        "test": {
            "time_to_finish": (66.57, 0.23),
            "collision": (0.35, 0.17),
            "timeout": (0.10, 0.10),
            "success": (99.55, 0.17),
        },
        "test-interaction": {
            "time_to_finish": (72.68, 0.27),
            "collision": (0.66, 0.13),
            "timeout": (0.20, 0.22),
            "success": (99.14, 0.11),
        },
    },
    "car-follower": {
        "test": {
            "time_to_finish": (61.20, 0.32),
            "collision": (3.90, 0.54),
            "timeout": (0.00, 0.00),
            "success": (96.10, 0.54),
        },
        "test-interaction": {
            "time_to_finish": (64.91, 0.51),
            "collision": (8.16, 1.22),
            "timeout": (0.00, 0.00),
            "success": (91.84, 1.22),
        },
    },
    "mlp": {
        "test": {
            "time_to_finish": (66.78, 2.85),
            "collision": (2.82, 1.25),
            "timeout": (1.56, 1.47),
            "success": (95.61, 2.52),
        },
        "test-interaction": {
            "time_to_finish": (71.88, 3.30),
            "collision": (5.72, 1.69),
            "timeout": (2.30, 1.95),
            "success": (91.97, 2.62),
        },
    },
    "deepset": {
        "test": {
            "time_to_finish": (64.52, 2.04),
            "collision": (4.59, 1.37),
            "timeout": (1.51, 1.13),
            "success": (93.90, 1.37),
        },
        "test-interaction": {
            "time_to_finish": (69.97, 3.35),
            "collision": (7.83, 1.81),
            "timeout": (2.57, 1.78),
            "success": (89.61, 1.15),
        },
    },
    "social-attention": {
        "test": {
            "time_to_finish": (65.27, 5.06),
            "collision": (6.45, 5.59),
            "timeout": (1.86, 1.48),
            "success": (91.68, 4.36),
        },
        "test-interaction": {
            "time_to_finish": (70.27, 5.21),
            "collision": (7.17, 4.75),
            "timeout": (2.04, 1.41),
            "success": (90.79, 3.53),
        },
    },
    "midas": {
        "test": {
            "time_to_finish": (68.61, 0.92),
            "collision": (1.26, 0.66),
            "timeout": (0.45, 0.22),
            "success": (98.29, 0.54),
        },
        "test-interaction": {
            "time_to_finish": (72.34, 0.74),
            "collision": (2.70, 1.14),
            "timeout": (0.46, 0.22),
            "success": (96.84, 1.05),
        },
    },
}

#: Table 2 (the paper's fig. 8c): planner → intersection kind → metric → (mean, std).
TABLE2: dict[str, dict[str, dict[str, Cell]]] = {
    "car-follower": {
        "t-intersection": {
            "collision": (4.20, 0.62),
            "timeout": (0.00, 0.00),
            "success": (95.80, 0.62),
        },
        "roundabout": {
            "collision": (2.88, 0.38),
            "timeout": (0.00, 0.00),
            "success": (97.12, 0.38),
        },
    },
    "mlp": {
        "t-intersection": {
            "collision": (2.66, 1.00),
            "timeout": (2.01, 1.89),
            "success": (95.33, 2.71),
        },
        "roundabout": {
            "collision": (3.38, 2.33),
            "timeout": (0.00, 0.00),
            "success": (96.62, 2.33),
        },
    },
    "midas": {
        "t-intersection": {
            "collision": (1.23, 0.59),
            "timeout": (0.39, 0.13),
            "success": (98.38, 0.62),
        },
        "roundabout": {
            "collision": (1.35, 1.01),
            "timeout": (0.68, 0.75),
            "success": (97.97, 0.39),
        },
    },
}
