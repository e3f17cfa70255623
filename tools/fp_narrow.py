"""The environment of the narrowed floating-point pass (``make pytest-narrow``; docs/results/README.md).

    python tools/fp_narrow.py               KEY=VALUE lines: NPY_DISABLE_CPU_FEATURES and OPENBLAS_CORETYPE
    python tools/fp_narrow.py --all         ... disabling every dispatched NumPy feature (its baseline kernels)
    python tools/fp_narrow.py [--all] -- CMD [ARGS...]   run CMD in that environment (``make pytest-narrow``)

NumPy picks its SIMD kernels (sin/cos/arctan2, ...) by CPU, OpenBLAS its dot/gemm kernels: a golden
recorded from their output on one machine fails on another. Running the fp_sensitive tests a second time
with other kernels makes such a golden fail on the developer's own machine. NumPy can only disable the
dispatched features this CPU has (it ignores the others with a warning, or errors on baseline ones), so
they are read from NumPy itself: the AVX-512 ones when the CPU has any, else all of them (AVX2/FMA3, i.e.
X86_V3 on NumPy 2.4). OPENBLAS_CORETYPE: Prescott (SSE3), which runs on every x86-64 CPU and is the one
no current CPU picks by itself; only on x86-64 (elsewhere OpenBLAS has other names). GLIBC_TUNABLES turns
off glibc's AVX2/FMA variants of libm (sin, cos, exp, ... are chosen by CPU too), so a golden of the
compiled core's libm output is checked against the other variants as well (x86-64 Linux only).
"""

from __future__ import annotations

import os
import platform
import sys


def dispatched_on_this_cpu() -> list[str]:
    """The NumPy features dispatched at run time that this CPU has, in NumPy's order."""
    try:
        from numpy._core import _multiarray_umath as mu  # NumPy >= 2
    except ImportError:  # pragma: no cover - NumPy 1.x
        from numpy.core import _multiarray_umath as mu  # type: ignore[no-redef]
    have = mu.__cpu_features__
    return [f for f in mu.__cpu_dispatch__ if have.get(f, False)]


def is_avx512(name: str) -> bool:
    return name.startswith("AVX512") or name in ("X86_V4", "AVX10")


def narrow_env(everything: bool = False) -> dict[str, str]:
    feats = dispatched_on_this_cpu()
    wide = [f for f in feats if is_avx512(f)]
    off = feats if everything or not wide else wide
    env = {"NPY_DISABLE_CPU_FEATURES": " ".join(off)} if off else {}
    if platform.machine().lower() in ("x86_64", "amd64"):
        env["OPENBLAS_CORETYPE"] = "Prescott"
        if sys.platform.startswith("linux"):
            env["GLIBC_TUNABLES"] = "glibc.cpu.hwcaps=-AVX2,-FMA,-AVX512F"
    return env


def main(argv: list[str] | None = None) -> int:
    args = sys.argv[1:] if argv is None else argv
    cmd: list[str] = []
    if "--" in args:
        cmd, args = args[args.index("--") + 1:], args[:args.index("--")]
    if args not in ([], ["--all"]) or ("--" in (sys.argv[1:] if argv is None else argv) and not cmd):
        print(__doc__, file=sys.stderr)
        return 2
    env = narrow_env(args == ["--all"])
    if cmd:
        print(" ".join(f"{k}='{v}'" for k, v in env.items()), "(tools/fp_narrow.py)", file=sys.stderr)
        os.execvpe(cmd[0], cmd, {**os.environ, **env})
    for k, val in env.items():
        print(f"{k}={val}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
