"""The allocator setting of the learner."""

from __future__ import annotations

import platform

import torch

from midas.learn.memory import keep_freed_memory


def test_keep_freed_memory_applies_on_glibc_and_allocation_still_works() -> None:
    assert keep_freed_memory() is (platform.libc_ver()[0] == "glibc")
    assert keep_freed_memory() is (platform.libc_ver()[0] == "glibc")  # idempotent
    x = torch.ones(128, 32, 128)  # 2 MiB blocks come from the heap now
    del x
    assert float(torch.ones(128, 32, 128).sum()) == 128 * 32 * 128
