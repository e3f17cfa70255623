"""The firmware build (firmware/, avr-gcc + avr-libc) and its static facts: size, pin map, robot table,
cycles per control update counted in the simulator. Skips with the reason when the tools are missing."""

from __future__ import annotations

import pathlib
import re
import shutil
import subprocess

import numpy as np
import pytest

import echinus as ec

ROOT = pathlib.Path(__file__).resolve().parents[1]
FW = ROOT / "firmware"
MEGA_PWM_PINS = {2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12, 13, 44, 45, 46}

needs_avr = pytest.mark.skipif(shutil.which("avr-g++") is None,
                               reason="avr-g++ not installed (apt-get install gcc-avr avr-libc)")


def pin_table() -> list[tuple[int, ...]]:
    text = (FW / "src" / "pins.h").read_text()
    rows = re.findall(r"X\(\s*(\d+),\s*(\d+),\s*(\d+),\s*(\d+),\s*(0x[0-9A-F]+),\s*(\d+),\s*(0x[0-9A-F]+),"
                      r"\s*(0x[0-9A-F]+),\s*(\d+),\s*(0x[0-9A-F]+),\s*(0x[0-9A-F]+),\s*(\d+)\)", text)
    return [tuple(int(c, 0) for c in r) for r in rows]


def test_pin_map_is_one_consistent_table() -> None:
    rows = pin_table()
    assert [r[0] for r in rows] == list(range(12))
    pwm = [r[1] for r in rows]
    assert len(set(pwm)) == 12 and set(pwm) <= MEGA_PWM_PINS
    dirs = [r[5] for r in rows]
    assert len(set(dirs)) == 12 and not set(dirs) & MEGA_PWM_PINS
    assert len({(r[2], r[3]) for r in rows}) == 12  # one timer channel per leg
    assert len({(r[6], r[8]) for r in rows}) == 12  # one direction bit per leg


def test_robot_config_matches_paper12() -> None:
    spec = ec.RobotSpec.paper12()
    text = (FW / "src" / "robot_config.h").read_text()
    nums = [float(x) for x in re.findall(r"([+-]\d\.\d+)f", text.split("ECHINUS_LEG_DIRS")[1])]
    np.testing.assert_allclose(np.reshape(nums, (-1, 3)), spec.leg_directions, atol=1e-8)
    assert float(re.search(r"STROKE_M ([\d.]+)f", text).group(1)) == pytest.approx(spec.stroke)
    assert float(re.search(r"LEG_SPEED_FULL ([\d.]+)f", text).group(1)) == pytest.approx(spec.leg_speed)


@needs_avr
def test_make_builds_elf_hex_and_prints_sizes() -> None:
    r = subprocess.run(["make", "-C", str(FW), "firmware"], capture_output=True, text=True)
    assert r.returncode == 0, r.stdout + r.stderr
    m = re.search(r"flash (\d+) of 262144 bytes .* RAM (\d+) of 8192 bytes", r.stdout)
    assert m, r.stdout
    flash, ram = int(m.group(1)), int(m.group(2))
    assert 2000 < flash < 64 * 1024 and 200 < ram < 4096  # leaves room for the stack (8 KB SRAM)
    assert (FW / "build" / "echinus.elf").is_file()
    hex_lines = (FW / "build" / "echinus.hex").read_text().splitlines()
    assert hex_lines[0].startswith(":") and hex_lines[-1] == ":00000001FF"


@needs_avr
def test_firmware_uses_the_shared_gait_header() -> None:
    r = subprocess.run(["make", "-C", str(FW), "-n", "-B", "firmware"], capture_output=True, text=True)
    assert "-I../cpp/include" in r.stdout
    assert "#include <echinus/gait.hpp>" in (FW / "src" / "main.cpp").read_text()
    assert "gait::step(" in (FW / "src" / "main.cpp").read_text()


@pytest.mark.skipif(shutil.which("g++") is None, reason="g++ not installed")
def test_fixed_point_law_matches_the_reference(tmp_path: pathlib.Path) -> None:
    """gait.hpp instantiated with the firmware's Q3.12 scalar (fixed.h, host build) against the double
    NumPy reference on random attitudes and headings: the same command for every leg that is not
    within 2e-3 of a region boundary."""
    from echinus.control import gait as G

    spec = ec.RobotSpec.paper12()
    rng = np.random.default_rng(7)
    k = 400
    q = rng.normal(size=(k, 4))
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    psi = rng.uniform(-np.pi, np.pi, k)
    src = tmp_path / "law.cpp"
    src.write_text(r'''
#include <cstdio>
#include <echinus/gait.hpp>
#include "fixed.h"
#include "robot_config.h"
using fx::Fx;
int main() {
  Fx d[36]; for (int i = 0; i < 36; ++i) d[i] = Fx((double)ECHINUS_LEG_DIRS[i]);
  auto p = echinus::gait::make_params<Fx>(Fx(0.2617993877991494), Fx(1.3089969389957472), Fx(0.056),
                                          echinus::gait::Law::paper);
  echinus::gait::State<Fx> st; echinus::gait::reset_state(st);
  double w, x, y, z, h;
  while (std::scanf("%lf %lf %lf %lf %lf", &w, &x, &y, &z, &h) == 5) {
    Fx q[4] = {Fx(w), Fx(x), Fx(y), Fx(z)}; Fx v[12];
    echinus::gait::step(st, p, d, 12, q, Fx(h), Fx(0.01), v);
    for (int n = 0; n < 12; ++n) std::printf("%d ", v[n] > Fx(0) ? 1 : -1);
    std::printf("\n");
  }
}
''')
    exe = tmp_path / "law"
    r = subprocess.run(["g++", "-std=c++17", "-O1", f"-I{ROOT / 'cpp' / 'include'}", f"-I{FW / 'src'}", str(src),
                        "-o", str(exe)], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    inp = "\n".join(" ".join(f"{c:.9f}" for c in (*qq, h)) for qq, h in zip(q, psi, strict=True))
    out = subprocess.run([str(exe)], input=inp, capture_output=True, text=True, check=True).stdout
    got = np.array([[int(c) for c in line.split()] for line in out.splitlines()])
    alpha, beta = np.radians(15.0), np.radians(75.0)
    r_ = np.stack([G.forward_direction(spec.leg_directions, qq, h) for qq, h in zip(q, psi, strict=True)])
    want = np.sign(G.region_speeds(r_, alpha, beta, 1.0))
    i, j, kk = r_[..., 0], r_[..., 1], r_[..., 2]
    margin = np.minimum.reduce([np.abs(kk), np.abs(i * i + j * j - np.cos(alpha) ** 2), np.abs(i + np.cos(beta)),
                                np.abs(i)])
    clear = margin > 2e-3
    assert clear.mean() > 0.95
    assert np.array_equal(got[clear], want[clear])
