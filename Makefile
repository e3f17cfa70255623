# echinus: the two commands that matter are `make demo` and `make test` (see README.md).
PYTHON ?= python3
VENV   ?= .venv
PY     := $(VENV)/bin/python
PIP    := $(VENV)/bin/pip
OUT    ?= out/demo
JOBS   ?= 2
# .ci/run adds ray: its sweep and tune tests run on a local Ray instance there
EXTRAS ?= test

.PHONY: demo test venv install install-test cpp-test pytest pytest-narrow lint typecheck avr-check firmware check-generated bench clean

$(VENV)/.created:
	$(PYTHON) -c 'import sys; sys.exit("echinus needs Python >= 3.11, found " + sys.version.split()[0]) if sys.version_info < (3, 11) else None'
	$(PYTHON) -m venv $(VENV)
	$(PIP) install -q --upgrade pip
	touch $@

venv: $(VENV)/.created

# A regular (non-editable) install: what users get from `pip install .`.
install: venv
	$(PIP) install -q .

install-test: venv
	$(PIP) install -q ".[$(EXTRAS)]"

demo: install
	$(VENV)/bin/echinus demo --out $(OUT)

cpp-test:
	cmake -S cpp -B build/cpp -G Ninja -DCMAKE_BUILD_TYPE=Release > /dev/null
	cmake --build build/cpp
	ctest --test-dir build/cpp --output-on-failure

avr-check:
	@if command -v avr-g++ > /dev/null; then $(MAKE) -C cpp/avr; else echo "avr-g++ not found: skipping the AVR build of gait.hpp (apt-get install gcc-avr avr-libc)"; fi

# The robot's firmware (ELF + HEX, flash/RAM use) and its software-in-the-loop harness (libsimavr).
firmware:
	@if command -v avr-g++ > /dev/null; then $(MAKE) -C firmware firmware; else echo "avr-g++ not found: skipping the firmware (apt-get install gcc-avr avr-libc)"; fi
	@if pkg-config --exists simavr 2> /dev/null; then $(MAKE) -C firmware sil; else echo "simavr not found: skipping the SIL harness (apt-get install simavr libsimavr-dev libelf-dev)"; fi

# The files generated from src/echinus/data/defaults.toml (C++ defaults, firmware headers, golden gait
# tables) and the protocol vectors must be up to date (tests/test_defaults.py checks the same).
check-generated: install-test
	$(PY) tools/gen_defaults.py --check

pytest: install-test
	$(PY) -m pytest -q -n $(JOBS) --dist loadgroup

# The fp_sensitive tests again with other floating-point kernels: NumPy's SIMD dispatch narrowed (its
# AVX-512 kernels off, or AVX2/FMA3 where the CPU has no AVX-512) and OpenBLAS's Prescott kernel, so a
# golden recorded from one machine's NumPy/BLAS output fails here too (tools/fp_narrow.py).
pytest-narrow: install-test
	$(PY) tools/fp_narrow.py -- $(PY) -m pytest -q -n $(JOBS) -m fp_sensitive

lint: install-test
	$(VENV)/bin/ruff check src tests benchmarks studies tools
	$(VENV)/bin/lint-imports  # the package's layers (pyproject.toml [tool.importlinter])

typecheck: install-test
	$(VENV)/bin/mypy

test: install-test check-generated cpp-test avr-check firmware lint typecheck pytest pytest-narrow

bench: install
	$(PY) benchmarks/throughput.py

clean:
	rm -rf build out .pytest_cache .mypy_cache .ruff_cache
