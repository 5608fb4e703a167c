"""Suite-wide settings: reproducible fuzzing and a memory ceiling.

* Hypothesis runs **derandomized** by default (examples are a function of the test), so
  the suite CI runs is the suite that ran here. ``pytest --hypothesis-profile=fuzz``
  draws fresh random examples on every run, for a fuzzing campaign.
* The test process (and the CLI subprocesses it starts) may map at most
  ``QUADSWARM_TEST_MEMORY_GIB`` GiB (default 12; the whole suite peaks near 1.5 GiB): a
  test whose input makes an allocation run away fails with ``MemoryError`` under its own
  name instead of the kernel killing the whole run.
"""

import os
import resource

from hypothesis import settings

settings.register_profile("default", derandomize=True, database=None)
settings.register_profile("fuzz", derandomize=False, max_examples=1000)
settings.load_profile(os.environ.get("HYPOTHESIS_PROFILE", "default"))

_GIB = 2**30


def _limit_address_space() -> None:
    wanted = int(float(os.environ.get("QUADSWARM_TEST_MEMORY_GIB", "12")) * _GIB)
    soft, hard = resource.getrlimit(resource.RLIMIT_AS)
    ceiling = wanted if hard == resource.RLIM_INFINITY else min(wanted, hard)
    if soft == resource.RLIM_INFINITY or soft > ceiling:
        resource.setrlimit(resource.RLIMIT_AS, (ceiling, hard))


_limit_address_space()
