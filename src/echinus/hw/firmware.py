"""The robot's firmware (firmware/, an atmega2560 ELF) built and run on simavr through a C harness over
libsimavr, loaded with ctypes (docs/firmware.md): UARTs in and out, leg pins, cycle markers.
"""

from __future__ import annotations

import ctypes
import os
import shutil
import subprocess
from pathlib import Path as FsPath
from typing import Any

import numpy as np
from numpy.typing import NDArray

from echinus.hw import wire as P

F_CPU = 16_000_000  # [Hz] the Mega 2560's clock


MCU = "atmega2560"


HOST_BAUD = 115200  # [bit/s]


IMU_BAUD = 115200  # [bit/s]


ELF_NAME = "echinus.elf"


LIB_NAME = "libechinus_sil.so"


class SilUnavailable(RuntimeError):
    """The SIL tool chain (avr-gcc, libsimavr) or the firmware sources are missing; the message says which."""


# ------------------------------------------------------------------------------------- artifacts
def find_firmware_dir(start: str | os.PathLike[str] | None = None) -> FsPath:
    """The firmware/ folder: $ECHINUS_FIRMWARE_DIR, else the first ``firmware/Makefile`` found walking up
    from ``start`` (default: the working directory), then from this file (a source checkout)."""
    env = os.environ.get("ECHINUS_FIRMWARE_DIR")
    if env:
        return FsPath(env)
    for base in (FsPath(start or os.getcwd()).resolve(), FsPath(__file__).resolve().parent):
        for d in (base, *base.parents):
            if (d / "firmware" / "Makefile").is_file() and (d / "firmware" / "src" / "main.cpp").is_file():
                return d / "firmware"
    raise SilUnavailable("firmware/ not found (set ECHINUS_FIRMWARE_DIR or run from a source checkout)")


def missing_tools() -> list[str]:
    """The tools the SIL build needs that are not installed (empty when all are there)."""
    out = []
    for tool, pkg in (("avr-g++", "gcc-avr avr-libc"), ("avr-objcopy", "binutils-avr"), ("make", "make"),
                      ("cc", "gcc"), ("pkg-config", "pkg-config")):
        if shutil.which(tool) is None:
            out.append(f"{tool} (apt-get install {pkg})")
    if shutil.which("pkg-config") and subprocess.run(["pkg-config", "--exists", "simavr"]).returncode != 0:
        out.append("libsimavr (apt-get install simavr libsimavr-dev libelf-dev)")
    return out


def build(firmware_dir: str | os.PathLike[str] | None = None, quiet: bool = True) -> tuple[FsPath, FsPath]:
    """``make -C firmware firmware sil``; returns (ELF, harness library). Raises SilUnavailable with the
    missing tools, or RuntimeError with make's output when the build fails."""
    miss = missing_tools()
    if miss:
        raise SilUnavailable("software-in-the-loop needs: " + ", ".join(miss))
    d = FsPath(firmware_dir) if firmware_dir is not None else find_firmware_dir()
    (d / "build").mkdir(exist_ok=True)
    import fcntl

    with open(d / "build" / ".lock", "w") as lock:  # parallel test workers build one at a time
        fcntl.flock(lock, fcntl.LOCK_EX)
        r = subprocess.run(["make", "-C", str(d), "firmware", "sil"], capture_output=True, text=True)
    if r.returncode != 0:
        raise RuntimeError(f"firmware build failed:\n{r.stdout}\n{r.stderr}")
    if not quiet:
        print(r.stdout.strip().splitlines()[-1])
    return d / "build" / ELF_NAME, d / "build" / LIB_NAME


# ------------------------------------------------------------------------------------- the chip
def _quiet(fn: Any) -> Any:
    """fn() with the process's stdout sent to /dev/null (libsimavr prints "Loaded N .text ..." there)."""
    import sys

    sys.stdout.flush()
    saved = os.dup(1)
    try:
        with open(os.devnull, "wb") as null:
            os.dup2(null.fileno(), 1)
            return fn()
    finally:
        os.dup2(saved, 1)
        os.close(saved)


class Firmware:
    """The firmware ELF running on a simulated atmega2560 (libsimavr via the C harness).

    ``write(uart, bytes)`` queues input (UART 0 = host, 1 = IMU; fed at the line rate), ``read(uart)``
    drains output, ``run(cycles)`` / ``run_for(seconds)`` advances the chip, ``legs()`` gives the signed
    PWM duty of every leg (+ = extend) read from the pins, ``markers()`` the (cycle, value) writes of the
    firmware's GPIOR0 marker (1 = control update starts, 3 = gait::step starts, 2 = it ended, 0 = update ends).
    """

    def __init__(self, elf: str | os.PathLike[str] | None = None, lib: str | os.PathLike[str] | None = None,
                 frequency: int = F_CPU, host_baud: int = HOST_BAUD, imu_baud: int = IMU_BAUD) -> None:
        if elf is None or lib is None:
            e, lb = build()
            elf = elf if elf is not None else e
            lib = lib if lib is not None else lb
        self.frequency = int(frequency)
        self._lib = ctypes.CDLL(str(lib))
        L = self._lib
        L.sil_open.restype = ctypes.c_void_p
        L.sil_open.argtypes = [ctypes.c_char_p, ctypes.c_char_p, ctypes.c_uint32, ctypes.c_uint32, ctypes.c_uint32]
        L.sil_close.argtypes = [ctypes.c_void_p]
        L.sil_write.argtypes = [ctypes.c_void_p, ctypes.c_int, ctypes.c_char_p, ctypes.c_int]
        L.sil_read.argtypes = [ctypes.c_void_p, ctypes.c_int, ctypes.c_char_p, ctypes.c_int]
        L.sil_pending.argtypes = [ctypes.c_void_p, ctypes.c_int]
        L.sil_flush.argtypes = [ctypes.c_void_p, ctypes.c_int]
        L.sil_run.argtypes = [ctypes.c_void_p, ctypes.c_uint64]
        L.sil_cycle.argtypes = [ctypes.c_void_p]
        L.sil_cycle.restype = ctypes.c_uint64
        L.sil_peek.argtypes = [ctypes.c_void_p, ctypes.c_uint32]
        L.sil_peek.restype = ctypes.c_uint8
        L.sil_legs.argtypes = [ctypes.c_void_p, ctypes.POINTER(ctypes.c_double)]
        L.sil_markers.argtypes = [ctypes.c_void_p, ctypes.POINTER(ctypes.c_uint64), ctypes.POINTER(ctypes.c_uint8),
                                  ctypes.c_int]
        self._h = _quiet(lambda: L.sil_open(str(elf).encode(), MCU.encode(), self.frequency, int(host_baud),
                                            int(imu_baud)))
        if not self._h:
            raise RuntimeError(f"simavr could not load {elf}")
        self.elf = FsPath(elf)
        self._legs = (ctypes.c_double * P.N_LEGS)()
        self._rbuf = ctypes.create_string_buffer(65536)
        self._mc = (ctypes.c_uint64 * 4096)()
        self._mv = (ctypes.c_uint8 * 4096)()

    def close(self) -> None:
        if self._h:
            self._lib.sil_close(self._h)
            self._h = None

    def __enter__(self) -> Firmware:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def __del__(self) -> None:
        try:
            self.close()
        except Exception:  # pragma: no cover - interpreter shutdown
            pass

    @property
    def cycle(self) -> int:
        return int(self._lib.sil_cycle(self._h))

    @property
    def time(self) -> float:
        """[s] simulated chip time since reset."""
        return self.cycle / self.frequency

    def write(self, uart: int, data: bytes) -> None:
        n = self._lib.sil_write(self._h, uart, bytes(data), len(data))
        if n != len(data):
            raise RuntimeError(f"UART{uart} input queue full ({n} of {len(data)} bytes queued)")

    def pending(self, uart: int) -> int:
        return int(self._lib.sil_pending(self._h, uart))

    def flush_input(self, uart: int) -> None:
        self._lib.sil_flush(self._h, uart)

    def read(self, uart: int = 0) -> bytes:
        out = b""
        while True:
            n = self._lib.sil_read(self._h, uart, self._rbuf, len(self._rbuf))
            out += self._rbuf.raw[:n]
            if n < len(self._rbuf):
                return out

    def run(self, cycles: int) -> None:
        state = self._lib.sil_run(self._h, int(cycles))
        if state in (6, 7):  # cpu_Done, cpu_Crashed (sim_avr.h)
            raise RuntimeError(f"the firmware stopped (simavr state {state}) at cycle {self.cycle}")

    def run_for(self, seconds: float) -> None:
        self.run(int(round(seconds * self.frequency)))

    def run_until(self, t: float) -> None:
        """Runs until chip time t [s]."""
        c = int(round(t * self.frequency)) - self.cycle
        if c > 0:
            self.run(c)

    def legs(self) -> NDArray[np.float64]:
        """Signed PWM duty of every leg in [-1, 1] (+ = extend), read from the pins."""
        self._lib.sil_legs(self._h, self._legs)
        return np.array(self._legs[:], dtype=np.float64)

    def peek(self, addr: int) -> int:
        return int(self._lib.sil_peek(self._h, addr))

    def markers(self) -> tuple[NDArray[np.uint64], NDArray[np.uint8]]:
        cs, vs = [], []
        while True:
            n = self._lib.sil_markers(self._h, self._mc, self._mv, 4096)
            cs.append(np.ctypeslib.as_array(self._mc)[:n].copy())
            vs.append(np.ctypeslib.as_array(self._mv)[:n].copy())
            if n < 4096:
                return np.concatenate(cs), np.concatenate(vs)


def update_cycles(cycles: NDArray[np.uint64], values: NDArray[np.uint8]) -> dict[str, Any]:
    """Cycles per control update (marker 1 -> 0) and of the law alone, gait::step (3 -> 2), from a marker
    log. Interrupts that fire inside (1 kHz tick, UART) are included, as on the chip."""
    upd, law = [], []
    start = law_start = None
    for c, v in zip(cycles.tolist(), values.tolist(), strict=True):
        if v == 1:
            start = c
        elif v == 3:
            law_start = c
        elif v == 2 and law_start is not None:
            law.append(c - law_start)
            law_start = None
        elif v == 0 and start is not None:
            upd.append(c - start)
            start = None

    def stats(a: list[int]) -> dict[str, float]:
        if not a:
            return {"n": 0}
        x = np.asarray(a, dtype=np.float64)
        return {"n": len(a), "mean": float(x.mean()), "min": float(x.min()), "max": float(x.max()),
                "p99": float(np.percentile(x, 99))}

    return {"update": stats(upd), "law": stats(law)}
