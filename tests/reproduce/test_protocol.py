"""The jobs by typed key: the plan names every job by its key, the experiments read the results
by the same keys, and a result that no job of the run has is an error naming the job."""

from __future__ import annotations

import pytest

from midas.reproduce.pipeline import assemble, plan, rule_policies
from midas.reproduce.policies import Policy
from midas.reproduce.protocol import MissingResultError, Results, RunJob, ShadowKey

HASHES = {"test": "a", "test-interaction": "b"}


def test_a_missing_result_is_an_error_naming_the_job() -> None:
    policies = [*rule_policies(), Policy("midas", 0, "pretrained:midas/0", "h")]
    names = [job.name for job in plan(policies, HASHES, "d")]
    assert "run/midas-0/noise=0/epsilon=0.01" in names and "shadow/midas" in names
    # Every job failed: the tables have gaps, and no error.
    gaps = assemble(policies, Results({}, failed=names))
    assert gaps["table1"] == {} and gaps["agreement"] == {} and gaps["interaction_settings"] == []
    # One job neither finished nor failed: the experiment that reads it names it.
    missing = "run/car-follower/noise=0.1/tie-break=original"
    with pytest.raises(MissingResultError, match=f"no result of job '{missing}'"):
        assemble(policies, Results({}, failed=[n for n in names if n != missing]))
    with pytest.raises(MissingResultError, match="no result of job 'shadow/mlp'"):
        Results({}, failed=names).get(ShadowKey("mlp"))
    # A plain mapping is any part of a run: what is not there is a gap.
    assert Results({}).get(ShadowKey("mlp")) is None


def test_the_keys_spell_the_plans_names() -> None:
    policies = rule_policies()
    names = {job.name for job in plan(policies, HASHES, "d")}
    keys = {
        RunJob(noise, tie_break=mode).key(p.label).name
        for p in policies
        for noise, mode in [(n, "uniform") for n in (0, 0.05, 0.1, 0.2, 0.3)]
        + [(0, "original"), (0.1, "original")]
    }
    assert names == keys | {"settings"}
    assert RunJob.parse("run/{label}/noise=0.1/tie-break=original") == RunJob(0.1, 0, "original")
    assert RunJob.parse("run/{label}/noise=0/epsilon=0.01") == RunJob(0.0, 0.01)
    with pytest.raises(MissingResultError, match="names no run job"):
        RunJob.parse("run/{label}/nosie=0.1")
