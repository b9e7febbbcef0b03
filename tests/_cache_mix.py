"""A numba cache that mixes two processes' entries, made on purpose.

Two pool workers that compile the same code at once each save their own cache entries,
and numba keeps, per entry, whichever was written last. A later process then loads one
worker's entries beside the other's. Such a mix must work whatever the interleaving.

:func:`assert_every_mix_works` makes every mix of one kind deterministically: it fills
a fresh cache with ``code`` run in a fresh process, then, for each entry in turn, removes
that entry alone and runs ``code`` in a process whose numba has compiled other
functions first (as a worker that ran another config has, so its numbering of compiled
functions differs from the process that filled the cache). That process compiles the
removed entry itself beside the ones it loads, and saves it, as the slower of two
racing workers does; a last process then loads the mix. Both must exit 0 and print what
the first process printed.
"""

from __future__ import annotations

import os
import shutil
import signal
import subprocess
import sys
import textwrap
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

# Compiled first by the process that recompiles an entry, so that numba numbers the
# functions it compiles next differently from the process that filled the cache.
SHIFT = textwrap.dedent(
    """
    import numba
    for _ in range(3):
        numba.njit(lambda x: x + 1)(1.0)
    """
)


def _run(code: str, cache: Path, what: str, shift: bool = False) -> str:
    env = {**os.environ, "NUMBA_CACHE_DIR": str(cache), "PYTHONPATH": str(ROOT)}
    script = (SHIFT if shift else "") + textwrap.dedent(code)
    done = subprocess.run(
        [sys.executable, "-c", script], env=env, capture_output=True, text=True, timeout=900
    )
    if done.returncode != 0:
        cause = (
            f"killed by {signal.Signals(-done.returncode).name}"
            if done.returncode < 0
            else f"exit status {done.returncode}"
        )
        tail = done.stderr.strip().splitlines()[-3:]
        raise AssertionError(f"{what}: {cause}; stderr ends: {tail}")
    return done.stdout


def entries(cache: Path) -> list[list[Path]]:
    """The files of each cache entry (its index and data files)."""
    found = []
    for index in sorted(cache.rglob("*.nbi")):
        stem = index.name[: -len(".nbi")]
        found.append([index, *sorted(index.parent.glob(f"{stem}.*.nbc"))])
    return found


def assert_every_mix_works(code: str, folder: Path) -> int:
    """Run ``code`` on every mix described in the module docstring; the entries mixed."""
    full = folder / "full"
    expected = _run(code, full, "the process that filled a fresh cache")
    assert expected.strip(), "the code under test printed nothing to compare"
    made = entries(full)
    assert made, "the code under test cached nothing"
    for i, files in enumerate(made):
        mix = folder / f"mix{i}"
        shutil.copytree(full, mix)
        for file in files:
            (mix / file.relative_to(full)).unlink()
        name = files[0].name
        again = _run(code, mix, f"recompiling {name} beside the other entries", shift=True)
        assert again == expected, f"recompiling {name}: {again!r} != {expected!r}"
        loaded = _run(code, mix, f"loading {name} recompiled beside the other entries")
        assert loaded == expected, f"loading the mix of {name}: {loaded!r} != {expected!r}"
        shutil.rmtree(mix)
    return len(made)
