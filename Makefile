# Entry points for a fresh machine. Each target sets up what it needs and is safe to re-run.
#
#   make run      virtualenv .venv, install swarm-emu, run the default mission
#   make test     virtualenv .venv-asan, build with AddressSanitizer + UBSan, run the test suite
#   make budget   build the SAMD21 image and check its flash/RAM budget (needs arm-none-eabi-gcc)
#   make bench    the benchmarks (print figures; not tests)
#   make dev      editable install in .venv with the test extras, for working on the code

PYTHON ?= python3
VENV := .venv
VENV_ASAN := .venv-asan
# libstdc++ is preloaded too: ASan's __cxa_throw interceptor needs it resolved before any C++
# extension (matplotlib's ft2font) throws, or the first C++ exception aborts the interpreter.
ASAN_LIBS = $(shell gcc -print-file-name=libasan.so) $(shell gcc -print-file-name=libstdc++.so)
# Python itself leaks by design at exit; the C code's leaks are not what these runs look for.
SANITIZER_ENV = LD_PRELOAD="$(ASAN_LIBS)" ASAN_OPTIONS=detect_leaks=0:abort_on_error=1 \
                UBSAN_OPTIONS=print_stacktrace=1:halt_on_error=1
PYTEST_ARGS ?=

.PHONY: run test test-plain budget bench dev clean

$(VENV)/.installed: pyproject.toml CMakeLists.txt
	$(PYTHON) -m venv $(VENV)
	$(VENV)/bin/python -m pip install -q --upgrade pip
	$(VENV)/bin/python -m pip install -q -e '.[test]'
	touch $@

$(VENV_ASAN)/.installed: pyproject.toml CMakeLists.txt
	$(PYTHON) -m venv $(VENV_ASAN)
	$(VENV_ASAN)/bin/python -m pip install -q --upgrade pip
	$(VENV_ASAN)/bin/python -m pip install -q -e '.[test]' \
	    -Ccmake.define.SWARMFW_SANITIZE=ON -Cbuild-dir=build/asan
	touch $@

run: $(VENV)/.installed
	$(VENV)/bin/pip install -q -e . --no-deps
	$(VENV)/bin/swarm-emu run

dev: $(VENV)/.installed
	$(VENV)/bin/pip install -q -e '.[test]' --no-deps

test: $(VENV_ASAN)/.installed
	$(VENV_ASAN)/bin/pip install -q -e '.[test]' --no-deps \
	    -Ccmake.define.SWARMFW_SANITIZE=ON -Cbuild-dir=build/asan
	$(SANITIZER_ENV) $(VENV_ASAN)/bin/python -m pytest $(PYTEST_ARGS)

test-plain: dev
	$(VENV)/bin/python -m pytest $(PYTEST_ARGS)

budget: $(VENV)/.installed
	$(VENV)/bin/swarm-emu budget

bench: dev
	$(VENV)/bin/pip install -q cmsisdsp
	$(VENV)/bin/python bench/bench_steps.py
	$(VENV)/bin/python bench/bench_plate.py
	$(VENV)/bin/python bench/bench_fft_vs_cmsis.py
	$(VENV)/bin/python bench/bench_target_cost.py
	$(VENV)/bin/python bench/bench_medium.py
	$(VENV)/bin/python bench/bench_listen_loss.py --seeds 3
	$(VENV)/bin/python bench/bench_lbt.py --seeds 2

clean:
	rm -rf build $(VENV) $(VENV_ASAN)
