"""stewart_ros.model.jit's cache report: which kernels a process loaded from numba's on-disk cache and
which it compiled, and why the cache could not serve, from numba's dispatcher statistics. A tiny
kernel in a module of its own, each time in a fresh process (numba keeps what it compiled in memory).
The whole package's kernels from a fresh colcon build: test_package_build."""

import json
import os
import subprocess
import sys
import textwrap
from pathlib import Path

KERNEL = textwrap.dedent("""
    from stewart_ros.model.jit import njit

    @njit
    def twice(x):
        return 2.0 * x
""")
PROBE = textwrap.dedent("""
    import json, sys
    sys.path.insert(0, sys.argv[1])
    import tiny_kernel
    from stewart_ros.model.jit import cache_report

    assert tiny_kernel.twice(1.5) == 3.0
    report = cache_report()
    print(json.dumps({"loaded": report.loaded, "compiled": report.compiled, "reasons": report.reasons,
                      "summary": report.summary(0.1)}))
""")


def run(folder: Path, cache_dir: Path | None = None) -> dict:
    env = {k: v for k, v in os.environ.items() if k != "NUMBA_CACHE_DIR"}
    if cache_dir is not None:
        env["NUMBA_CACHE_DIR"] = str(cache_dir)
    done = subprocess.run(
        [sys.executable, "-c", PROBE, str(folder)], capture_output=True, text=True, env=env, timeout=300
    )
    assert done.returncode == 0, done.stderr
    return json.loads(done.stdout.strip().splitlines()[-1])


def test_a_kernel_is_compiled_once_with_its_reason_then_loaded(tmp_path):
    (tmp_path / "tiny_kernel.py").write_text(KERNEL)
    first = run(tmp_path)
    assert first["compiled"] == ["tiny_kernel.twice"] and first["loaded"] == []
    assert first["reasons"] == ["no cache yet (the install did not warm it; `python -m stewart_ros.apps.warmup` does)"]
    assert first["summary"].startswith("numba kernels: 0 loaded from the cache, 1 compiled, in 0.1 s (compiled: ")
    second = run(tmp_path)
    assert second["loaded"] == ["tiny_kernel.twice"] and second["compiled"] == [] and second["reasons"] == []
    assert second["summary"] == "numba kernels: 1 loaded from the cache, 0 compiled, in 0.1 s"
    # The source changed: its cache is of other sources.
    (tmp_path / "tiny_kernel.py").write_text(KERNEL + "\n# changed\n")
    changed = run(tmp_path)
    assert changed["compiled"] == ["tiny_kernel.twice"] and changed["reasons"] == ["the cache is of other sources"]


def test_a_cache_elsewhere_is_named(tmp_path):
    """NUMBA_CACHE_DIR (or a read-only install, where numba falls back to the user's cache) keeps the
    kernels away from the cache the build made: the report says so instead of compiling silently."""
    (tmp_path / "tiny_kernel.py").write_text(KERNEL)
    run(tmp_path)  # a cache next to the source, which NUMBA_CACHE_DIR then bypasses
    elsewhere = run(tmp_path, tmp_path / "numba_cache")
    assert elsewhere["compiled"] == ["tiny_kernel.twice"]
    assert elsewhere["reasons"] == ["NUMBA_CACHE_DIR is set, so numba caches there, not next to the installed sources"]
    assert run(tmp_path, tmp_path / "numba_cache")["loaded"] == ["tiny_kernel.twice"]
