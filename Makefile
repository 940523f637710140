# usps: `make derive` regenerates generated/, `make test` runs the whole suite.
# PYTHON=/path/to/python uses an existing environment; otherwise .venv is created and used.

PYTHON ?=
ifeq ($(strip $(PYTHON)),)
VENV := .venv
PY := $(VENV)/bin/python
BOOTSTRAP := $(PY)
else
PY := $(PYTHON)
BOOTSTRAP :=
endif

# SymPy's output must not depend on hash randomisation: regeneration is byte-identical
export PYTHONHASHSEED := 0

.PHONY: derive test deps demo toolchain firmware pil fuzz bench wheel docs clean

# Debian packages the tests need: the Cortex-M4F cross compiler, newlib, QEMU, clang with its
# sanitizer/libFuzzer runtime, valgrind (installed only when one is missing; CI runs as root)
APT_PACKAGES := gcc-arm-none-eabi libnewlib-arm-none-eabi qemu-system-arm clang libclang-rt-14-dev valgrind
toolchain:
	@dpkg -s $(APT_PACKAGES) >/dev/null 2>&1 || { \
	  echo "installing $(APT_PACKAGES)"; \
	  $(SUDO) apt-get update -qq && DEBIAN_FRONTEND=noninteractive $(SUDO) apt-get install -y -qq \
	    --no-install-recommends $(APT_PACKAGES) >/dev/null; }
SUDO := $(shell [ "$$(id -u)" = 0 ] || echo sudo)

.venv/bin/python:
	python3 -m venv .venv
	$@ -m pip install --quiet --upgrade pip

# non-editable: the C extensions are (re)built from generated/ on every install
deps: $(BOOTSTRAP)
	$(PY) -m pip install --quiet '.[test]'

derive: $(BOOTSTRAP)
	$(PY) -m pip install --quiet $$($(PY) -m derive --requirements)  # pyproject's derive extra
	$(PY) -m derive --out generated

# lint and types first (seconds), then the suite
test: toolchain deps
	$(PY) -m ruff check src derive tests
	$(PY) -m mypy
	$(PY) -m pytest -q

# the paper's figures, metrics and an animation in out/
demo: $(BOOTSTRAP)
	$(PY) -m pip install --quiet .
	$(PY) -m usps.cli report --out out
	$(PY) -m usps.cli animate --scenario fig2a --controller pd --duration 20 --out out/fig2a_pd.gif

# Cortex-M4F builds, budgets and the QEMU run of the firmware example: out/firmware/report.md
firmware: toolchain deps
	$(PY) -m usps.firmware --out out/firmware

# processor-in-the-loop: Fig. 2(a) (18) flown 10 s at 200 Hz with the controller on an emulated Cortex-M4F,
# against the host's single-precision run; last line `pil: N ticks, max |q - q_host| X m, worst tick W instructions`
pil: toolchain deps
	$(PY) -m usps.pil --scenario fig2a --controller pd --duration 10 --rate 200

# longer fuzzing of the C entry points under ASan + UBSan (make test runs 30 s of it)
FUZZ_SECONDS ?= 600
fuzz: toolchain deps
	USPS_FUZZ_SECONDS=$(FUZZ_SECONDS) $(PY) -m pytest -q -s tests/test_robustness.py -k fuzz

# benchmarks against the peers (SymForce C++, CasADi): out/bench.md, out/bench.json (not part of make test)
bench: toolchain deps
	@dpkg -s libeigen3-dev >/dev/null 2>&1 || { $(SUDO) apt-get update -qq && DEBIAN_FRONTEND=noninteractive $(SUDO) apt-get install -y -qq --no-install-recommends libeigen3-dev >/dev/null; }
	$(PY) -m pip install --quiet 'symforce==0.12.0' '.[test,bench]'
	$(PY) tests/bench/bench.py

# sdist and wheel in dist/, the wheel repaired to a manylinux tag in dist/wheelhouse/ (auditwheel, patchelf)
# pyproject's wheel extra, without installing usps itself
WHEEL_TOOLS = $$($(PY) -c "import tomllib; print(' '.join(tomllib.load(open('pyproject.toml', 'rb'))['project']['optional-dependencies']['wheel']))")
wheel: $(BOOTSTRAP)
	$(PY) -c "import build, auditwheel, patchelf" 2>/dev/null || $(PY) -m pip install --quiet $(WHEEL_TOOLS)
	rm -rf dist
	$(PY) -m build --outdir dist .
	PATH="$(dir $(abspath $(PY))):$$PATH" $(PY) -m auditwheel repair --wheel-dir dist/wheelhouse dist/usps-*.whl

# the documentation site (MkDocs, API reference from the docstrings) in out/site; warnings are errors
docs: $(BOOTSTRAP)
	$(PY) -m pip install --quiet '.[docs]'
	$(PY) -m mkdocs build --strict --site-dir out/site

clean:
	rm -rf build dist out .pytest_cache src/*.egg-info
