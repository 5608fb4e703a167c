"""numpy's vector code capped at the level the golden digests are made at: AVX2 (``X86_V3``) on x86-64.

numpy picks its loops at import among the instruction sets of the CPU. On a CPU with AVX-512 (``X86_V4`` and the
``AVX512_*`` targets of its dispatch list) some of its transcendental functions (``sin``, ``arctan2``, ``exp``)
round differently in the last bit, so whole episodes of the search task, of ``cbf`` and of the two-vehicle law
differ from those of an AVX2 machine (measured 2026-12-25 on an AMD EPYC with AVX-512: 21 of the 843 golden
digests, and all equal once these targets were off). The golden digests (:mod:`tests.golden`) are defined at
AVX2, wherever they are made or checked: :func:`cap_numpy_dispatch` sets ``NPY_DISABLE_CPU_FEATURES`` to this
machine's targets above it before numpy is imported (``tests/conftest.py``, the first thing it does, and
``python -m tests.golden``); the CLI subprocesses of the tests inherit it. A value the user set is kept. Nothing
is changed on other architectures (an ARM machine rounds otherwise again: there the digests differ and the
golden tests say where the file was made).

This module imports no numpy: it must run before numpy is imported.
"""

from __future__ import annotations

import os
import platform
import subprocess
import sys
import warnings

VARIABLE = "NPY_DISABLE_CPU_FEATURES"

# The targets of numpy's dispatch list above AVX2 that this CPU has (numpy >= 2.4 names them X86_V4, AVX512_ICL,
# AVX512_SPR; older numpy AVX512F, AVX512_SKX, ...). Only names in the list may be given: numpy warns on others.
_PROBE = """
try:
    from numpy._core._multiarray_umath import __cpu_dispatch__ as dispatch, __cpu_features__ as features
except ImportError:
    from numpy.core._multiarray_umath import __cpu_dispatch__ as dispatch, __cpu_features__ as features
print(" ".join(name for name in dispatch if features.get(name) and (name == "X86_V4" or name.startswith("AVX512"))))
"""


def targets_above_avx2() -> str:
    """The space-separated names of numpy's dispatch targets above AVX2 that this machine has ("" if none), from
    a fresh interpreter (this one may not import numpy yet)."""
    done = subprocess.run([sys.executable, "-c", _PROBE], capture_output=True, text=True, timeout=300,
                          env={key: value for key, value in os.environ.items() if key != VARIABLE})
    if done.returncode != 0:
        raise RuntimeError(f"tests.numerics: could not read numpy's dispatch targets: {done.stderr.strip()[-500:]}")
    return done.stdout.strip()


def cap_numpy_dispatch() -> str | None:
    """Set ``NPY_DISABLE_CPU_FEATURES`` to this machine's targets above AVX2, for this process and its children;
    the value set, or None where nothing was set (the variable is set already, another architecture, no such
    target, or numpy imported already: then the cap would hold only in child processes, so it is not set, with a
    warning; the golden tests then fail and say where their file was made)."""
    if VARIABLE in os.environ or platform.machine().lower() not in ("x86_64", "amd64"):
        return None
    names = targets_above_avx2()
    if not names:
        return None
    if "numpy" in sys.modules:
        warnings.warn(f"numpy was imported before tests.numerics could cap its vector code at AVX2 (this machine has "
                      f"{names}): the golden digests will differ; run with {VARIABLE}='{names}'", stacklevel=2)
        return None
    os.environ[VARIABLE] = names
    return names
