"""The builder of the compiled kernels: the cache, its key, the choice and the
failures (no compiler, a failing compiler, an unwritable cache), on a small C
source."""

import ctypes
import os
import shutil
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

from spd_envs import native

pytestmark = pytest.mark.skipif(
    os.name != "posix" or not any(shutil.which(c) for c in ("cc", "gcc", "clang")),
    reason="needs a C compiler on a POSIX system",
)

SOURCE = b"int answer(int x) { return 2 * x + 40; }\n"


class KernelUnavailable(native.NativeUnavailable):
    pass


@pytest.fixture()
def cache(tmp_path, monkeypatch):
    """An empty cache directory, nothing loaded or warned in this process."""
    monkeypatch.setenv(native.CACHE_DIR_ENV, str(tmp_path / "cache"))
    monkeypatch.delenv("CC", raising=False)
    monkeypatch.setattr(native, "_loaded", {})
    monkeypatch.setattr(native, "_warned", set())
    return tmp_path / "cache"


@pytest.fixture()
def counting_cc(tmp_path, monkeypatch):
    """$CC: the real compiler behind a script that counts its runs in a file."""
    real = next(shutil.which(c) for c in ("cc", "gcc", "clang") if shutil.which(c))
    log = tmp_path / "runs"
    script = tmp_path / "counting-cc"
    script.write_text(f"#!/bin/sh\necho run >> {log}\nexec {real} \"$@\"\n")
    script.chmod(0o755)
    monkeypatch.setenv("CC", str(script))
    return lambda: len(log.read_text().splitlines()) if log.exists() else 0


def _libraries(cache: Path, name: str = "answer") -> list[Path]:
    return sorted(cache.glob(f"{name}-*.so")) + sorted(cache.glob(f"{name}-*.dylib"))


def test_builds_once_then_loads_from_the_cache(cache, counting_cc):
    lib = native.load_library("answer", SOURCE)
    assert lib.answer(1) == 42
    assert counting_cc() == 1
    [library] = _libraries(cache)
    assert not list(cache.glob(".build-*"))  # no temporary left behind
    stamp = library.stat().st_mtime_ns
    assert native.load_library("answer", SOURCE) is lib  # memoized in the process
    native._loaded.clear()  # as a new process
    assert native.load_library("answer", SOURCE).answer(5) == 50
    assert counting_cc() == 1 and library.stat().st_mtime_ns == stamp  # loaded, not rebuilt


def test_the_key_changes_with_the_source_the_flags_and_the_key_parts(cache):
    native.load_library("answer", SOURCE)
    other = SOURCE.replace(b"40", b"41")
    assert native.load_library("answer", other).answer(1) == 43
    native.load_library("answer", SOURCE, flags=(*native.DEFAULT_FLAGS, "-DUNUSED=1"))
    native.load_library("answer", SOURCE, key=("version 2",))
    native.load_library("answer", SOURCE, link=("-lm", "-lc"))
    assert len(_libraries(cache)) == 5
    native._loaded.clear()
    native.load_library("answer", SOURCE, key=("version 2",))
    assert len(_libraries(cache)) == 5  # the same parts, the same file


def test_configure_runs_once_and_can_refuse(cache):
    calls = []

    def configure(lib, path):
        calls.append(path)
        lib.answer.restype = ctypes.c_int
        lib.answer.argtypes = [ctypes.c_int]

    lib = native.load_library("answer", SOURCE, configure=configure)
    native.load_library("answer", SOURCE, configure=configure)
    assert lib.answer(0) == 40 and calls == _libraries(cache)

    def refuse(lib, path):
        raise KernelUnavailable(f"{path.name} is of another layout")

    with pytest.raises(KernelUnavailable, match="of another layout"):
        native.load_library("answer", SOURCE.replace(b"40", b"39"), configure=refuse)
    with pytest.raises(KernelUnavailable, match="of another layout"):  # the failure is kept
        native.load_library("answer", SOURCE.replace(b"40", b"39"))


def test_parallel_processes_build_one_library(cache):
    code = textwrap.dedent(f"""
        from spd_envs import native
        print(native.load_library("answer", {SOURCE!r})._name)
    """)
    workers = [subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE,
                                stderr=subprocess.PIPE, text=True, env=os.environ.copy())
               for _ in range(3)]
    outputs = [w.communicate(timeout=120) for w in workers]
    assert all(w.returncode == 0 for w in workers), outputs
    assert len({out for out, _ in outputs}) == 1
    assert len(_libraries(cache)) == 1


def test_no_compiler(cache, monkeypatch):
    monkeypatch.setenv("CC", "/nonexistent/cc")
    with pytest.raises(KernelUnavailable, match=r"\$CC \('/nonexistent/cc'\) was not found"):
        native.load_library("answer", SOURCE, error=KernelUnavailable)
    monkeypatch.delenv("CC")
    monkeypatch.setenv("PATH", str(cache.parent / "empty"))
    with pytest.raises(native.NativeUnavailable, match="no C compiler found"):
        native.load_library("answer", SOURCE)
    assert not cache.exists() or not _libraries(cache)


def test_a_failing_compiler_is_quoted(cache, tmp_path, monkeypatch):
    fake = tmp_path / "broken-cc"
    fake.write_text("#!/bin/sh\necho 'broken-cc: cannot compile today' >&2\nexit 3\n")
    fake.chmod(0o755)
    monkeypatch.setenv("CC", str(fake))
    with pytest.raises(KernelUnavailable,
                       match=r"compiling answer.c failed \(exit status 3\): broken-cc: cannot"):
        native.load_library("answer", SOURCE, error=KernelUnavailable)
    monkeypatch.delenv("CC")
    with pytest.raises(native.NativeUnavailable, match=r"answer.c:1.*error"):
        native.load_library("answer", b"int answer(int x) { return x +; }\n")
    assert not _libraries(cache) and not list(cache.glob(".build-*"))


def test_an_unwritable_cache_names_the_variable(tmp_path, monkeypatch):
    blocker = tmp_path / "file"
    blocker.write_text("")
    monkeypatch.setenv(native.CACHE_DIR_ENV, str(blocker / "cache"))
    monkeypatch.setattr(native, "_loaded", {})
    with pytest.raises(native.NativeUnavailable,
                       match=r"is not writable .*set SPD_ENVS_CACHE_DIR to a writable"):
        native.load_library("answer", SOURCE)


def test_cache_directory_order(monkeypatch, tmp_path):
    monkeypatch.setenv(native.CACHE_DIR_ENV, str(tmp_path / "a"))
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "b"))
    assert native.cache_dir() == tmp_path / "a"
    monkeypatch.delenv(native.CACHE_DIR_ENV)
    assert native.cache_dir() == tmp_path / "b" / "spd-dmp"
    monkeypatch.delenv("XDG_CACHE_HOME")
    monkeypatch.setenv("HOME", str(tmp_path / "home"))
    assert native.cache_dir() == tmp_path / "home" / ".cache" / "spd-dmp"


def test_the_choice_by_argument_then_environment(monkeypatch):
    monkeypatch.delenv("SPD_TEST_KERNEL", raising=False)
    resolve = lambda v: native.resolve_choice(v, argument="kernel", env_var="SPD_TEST_KERNEL")  # noqa: E731
    assert resolve(None) == "auto" and resolve("C") == "c"
    monkeypatch.setenv("SPD_TEST_KERNEL", "python")
    assert resolve(None) == "python" and resolve("auto") == "auto"
    monkeypatch.setenv("SPD_TEST_KERNEL", "fast")
    with pytest.raises(ValueError, match="environment variable SPD_TEST_KERNEL must be one of"):
        resolve(None)
    with pytest.raises(ValueError, match=r"kernel must be one of 'auto', 'python', 'c'; found 3"):
        resolve(3)


def test_select_falls_back_once_with_the_reason(monkeypatch):
    monkeypatch.setattr(native, "_warned", set())

    def unavailable():
        raise KernelUnavailable("no compiler here")

    warned = []
    assert native.select("python", unavailable, argument="kernel", warn=warned.append) == (
        None, None)
    assert native.select("auto", lambda: "lib", argument="kernel", warn=warned.append) == (
        "lib", None)
    assert native.select("auto", unavailable, argument="kernel", warn=warned.append) == (
        None, "no compiler here")
    assert warned == ["no compiler here"]
    with pytest.raises(KernelUnavailable, match="kernel='c' was asked for, but no compiler"):
        native.select("c", unavailable, argument="kernel", warn=warned.append,
                      error=KernelUnavailable)
    with pytest.warns(UserWarning, match=r"the kernel is unavailable \(why\); using the "
                                         r"Python path .*Set SPD_TEST_KERNEL=python"):
        native.warn_fallback("the kernel", "why", env_var="SPD_TEST_KERNEL")
    import warnings
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        native.warn_fallback("the kernel", "why", env_var="SPD_TEST_KERNEL")  # once only
