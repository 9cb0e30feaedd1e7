"""The compiled kernels' cache is keyed by the engine's whole source (core.engine.jit): numba checks
a cached kernel against its own file only, and the engine's kernels inline helpers from other files,
so an edit to a helper alone used to leave the old machine code running."""

from __future__ import annotations

import shutil
from pathlib import Path

import numba

from core.engine import jit, laws, relax, tangent
from core.engine.elements import common, contacts, folds, hinges, members


def _copy(tmp: Path) -> Path:
    folder = tmp / "engine"
    shutil.copytree(jit.ENGINE, folder, ignore=shutil.ignore_patterns("__pycache__"))
    return folder


def test_the_hash_changes_with_any_file_of_the_engine(tmp_path: Path) -> None:
    folder = _copy(tmp_path)
    base = jit.source_hash(folder)
    assert base == jit.source_hash(jit.ENGINE) == jit.SOURCE_HASH
    helper = folder / "elements" / "folds.py"  # a helper the relaxation and the tangent inline, not a kernel's own file
    text = helper.read_text()
    helper.write_text(text.replace("FOLD_MASS_FACTOR = 1.0", "FOLD_MASS_FACTOR = 1.5"))
    changed = jit.source_hash(folder)
    assert changed != base
    helper.write_text(text)
    assert jit.source_hash(folder) == base
    (folder / "extra.py").write_text("X = 1\n")
    assert jit.source_hash(folder) != base


def test_every_kernel_caches_in_the_directory_of_this_source() -> None:
    modules = (relax, tangent, laws, common, members, hinges, contacts, folds)
    kernels = [value for module in modules for value in vars(module).values()
               if isinstance(value, numba.core.registry.CPUDispatcher)]
    assert len(kernels) >= 15
    for kernel in kernels:
        assert kernel._cache is not None, kernel  # noqa: SLF001 - numba's own record of where it caches
        path = Path(kernel._cache._cache_path)  # noqa: SLF001
        assert path.is_relative_to(jit.CACHE_DIR), (kernel, path)
    assert jit.CACHE_DIR.name == f"engine-{jit.SOURCE_HASH}"


def test_other_versions_caches_are_removed_and_a_given_root_is_kept(tmp_path: Path) -> None:
    root = tmp_path / "numba"
    (root / "engine-0000").mkdir(parents=True)
    (root / "engine-0000" / "relax.nbi").write_text("stale")
    (root / "engine-abcd").mkdir()
    assert jit.cache_dir("abcd", None, root) == root / "engine-abcd"
    assert not (root / "engine-0000").exists()
    assert (root / "engine-abcd").is_dir()
    user = tmp_path / "mine"
    (user / "engine-0000").mkdir(parents=True)
    assert jit.cache_dir("abcd", str(user), root) == user / "engine-abcd"
    assert (user / "engine-0000").is_dir()  # a directory the user chose is theirs: nothing removed there
