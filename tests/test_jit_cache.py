"""The on-disk cache of the compiled kernels survives a checkout whose cache predates a
moved type (flexarm.jit's index loader)."""

import pickle
import sys
import types

import pytest
from numba.core import caching

import flexarm.jit  # noqa: F401  (installs the loader)


def _moved_type_index(tmp_path):
    """An index file whose overloads name ``flexarm_moved_module.Moved``, a class that
    existed when it was written and is gone now (as ``flexarm.sim.plant.Work`` after the
    split of the plant)."""
    module = types.ModuleType("flexarm_moved_module")
    sys.modules[module.__name__] = module

    class Moved:
        pass
    Moved.__module__, Moved.__qualname__ = module.__name__, "Moved"
    module.Moved = Moved
    index = caching.IndexDataCacheFile(str(tmp_path), "kernel", "stamp-then")
    with open(index._index_path, "wb") as out:
        pickle.dump(index._version, out, protocol=-1)
        out.write(pickle.dumps(("stamp-then", {(Moved(),): "kernel-1.nbc"}), protocol=-1))
    del module.Moved
    return index


def test_an_index_naming_a_moved_type_is_stale_not_an_error(tmp_path):
    index = _moved_type_index(tmp_path)
    try:
        assert index._load_index() == {}
    finally:
        del sys.modules["flexarm_moved_module"]


def test_numbas_own_loader_raises_on_it(tmp_path):
    """The counterpart: numba's loader, unpatched, raises on the same file."""
    index = _moved_type_index(tmp_path)
    try:
        with pytest.raises(AttributeError):
            flexarm.jit._load_index(index)
    finally:
        del sys.modules["flexarm_moved_module"]
