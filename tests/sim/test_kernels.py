"""The kernels' codes and column indices follow the name tuples that order them."""

from __future__ import annotations

from midas.roads.resolve import builtin_map
from midas.sim import kernels as K
from midas.sim.config import COLLISION_SHAPES, FEATURE_GROUPS, REWARD_TERMS, SimConfig
from midas.sim.state import Constants, feature_slices


def test_every_name_has_its_index() -> None:
    tables = {
        K.OUTCOMES: (K.RUNNING, K.SUCCESS, K.COLLISION, K.TIMEOUT),
        K.HYPOTHESES: (K.HYP_CURRENT, K.HYP_STOP_GO, K.HYP_GO_STOP, K.HYP_GO_GO),
        REWARD_TERMS: (K.R_TIME, K.R_SPEED, K.R_TIMEOUT, K.R_STALEMATE, K.R_COLLISION, K.R_FOLLOW),
        FEATURE_GROUPS: (K.F_POS, K.F_VEL, K.F_HEAD, K.F_WP, K.F_TTC, K.F_GAP),
        COLLISION_SHAPES: (K.CIRCLE, K.RECTANGLE),
    }
    for names, indices in tables.items():
        assert sorted(indices) == list(range(len(names))), names
    assert len(K.OUTCOMES) == K.EMPTY


def test_constants_read_the_config() -> None:
    cfg = SimConfig(dt=0.05, max_steps=300, action_noise=0.2, collision_shape="rectangle")
    c = Constants.build(builtin_map(), cfg)
    assert (c.dt, c.max_steps, c.action_noise) == (0.05, 300.0, 0.2)
    assert (c.time_w, c.time_b) == cfg.reward.time
    assert c.shape == K.RECTANGLE and c.half_length == 1.5
    offsets = {g: c.feat_off[FEATURE_GROUPS.index(g)] for g in FEATURE_GROUPS}
    assert offsets == {g: sl.start for g, sl in feature_slices(cfg).items()}
    off = Constants.build(builtin_map(), SimConfig(features=("ttc",)))
    assert list(off.feat_off) == [-1, -1, -1, -1, 0, -1]
