"""The numba kernels' cache (models/compiled.py): keyed by every kernel source file."""
from __future__ import annotations

from pathlib import Path

import numba
import pytest

from models import compiled


def test_cache_digest_changes_with_any_kernel_source():
    # A kernel calling another file's kernel must not run that file's old code from the
    # cache: the directory's digest covers every source, so an edit of any one changes it
    # (numba's own check looks at the defining file only).
    base = compiled.source_digest([b"def f(): pass", b"def g(): pass"])
    assert base == compiled.source_digest([b"def f(): pass", b"def g(): pass"])
    assert base != compiled.source_digest([b"def f(): pass", b"def g(): return 1"])
    # the split between files counts (each content is prefixed by its length)
    assert compiled.source_digest([b"ab", b"c"]) != compiled.source_digest([b"a", b"bc"])
    directory = compiled.cache_directory()
    if directory is not None:       # None only where the project root is read-only
        sources = [(compiled.ROOT / name).read_bytes() for name in compiled.KERNEL_SOURCES]
        assert Path(directory).name == "numba-" + compiled.source_digest(sources)
        # the kernels of all three files are cached there, and numba's setting is restored
        from controller import kernels as control
        from fem_soil import cutting, kernels
        for dispatcher in (kernels.soil_step, cutting._fee_kernel, control.implicit_law):
            assert Path(dispatcher._cache._cache_path).is_relative_to(directory)
        assert numba.config.CACHE_DIR != directory


def test_kernel_outside_the_listed_sources_is_refused():
    # a kernel in a file that the digest does not cover would bring the staleness back
    def doubled(x):
        return 2.0 * x
    with pytest.raises(RuntimeError, match="KERNEL_SOURCES"):
        compiled.kernel(doubled)
