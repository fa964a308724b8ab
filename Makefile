# fenics_rolling: `make demo` and `make test` do all the set-up on a fresh Debian 12 or 13 machine
# (as root, or with sudo), and are idempotent: a second run installs nothing.

SHELL := /bin/bash
VENV := .venv
PY := $(VENV)/bin/python
APT_PACKAGES := python3-dolfinx python3-petsc4py python3-mpi4py python3-gmsh python3-pytest python3-pytest-xdist \
	python3-matplotlib python3-h5py python3-slepc4py python3-venv python3-setuptools python3-pip libopenblas0 \
	openmpi-bin make
# Pictures of the wheel: Debian 12 has no pyvista, and its venv takes pyvista and imageio from
# PyPI (requirements-pypi.txt; those VTK wheels draw off-screen by EGL). Later releases package
# them; their VTK draws on X only, so they also get Xvfb (fenics_rolling/post/display.py).
CODENAME := $(shell . /etc/os-release 2>/dev/null && echo $$VERSION_CODENAME)
ifeq ($(CODENAME),bookworm)
PYPI_REQUIREMENTS := requirements-pypi.txt
else
APT_PACKAGES += python3-pyvista python3-imageio xvfb xauth
PYPI_REQUIREMENTS :=
endif
SUDO := $(shell [ "$$(id -u)" = 0 ] || echo sudo)
# Open MPI refuses root unless told; one rank per core, no BLAS threads on top of MPI ranks.
export OMPI_ALLOW_RUN_AS_ROOT := 1
export OMPI_ALLOW_RUN_AS_ROOT_CONFIRM := 1
MPIRUN := OMP_NUM_THREADS=1 OPENBLAS_NUM_THREADS=1 mpirun --oversubscribe -n 2
DEMO_OUT ?= results/demo
# The serial suite runs in one pytest-xdist worker per core (a test file stays on one worker,
# so that its module fixtures are computed once), one BLAS thread each.
TEST_JOBS ?= $(shell nproc 2>/dev/null || echo 2)
PYTEST_SERIAL := OMP_NUM_THREADS=1 OPENBLAS_NUM_THREADS=1 $(PY) -m pytest -q -n $(TEST_JOBS) --dist loadfile

.PHONY: setup demo test test-serial test-quick benchmark study docs clean

setup: $(VENV)/.installed

# Debian packages: install only the missing ones (PACKAGES: another list, as docs does).
.PHONY: apt
PACKAGES = $(APT_PACKAGES)
apt:
	@missing=$$(for p in $(PACKAGES); do \
		dpkg-query -W -f='$${Status}\n' $$p 2>/dev/null | grep -q '^install ok installed' || echo $$p; \
	done); \
	if [ -n "$$missing" ]; then \
		echo "installing Debian packages:" $$missing; \
		$(SUDO) apt-get update -q && \
		DEBIAN_FRONTEND=noninteractive $(SUDO) apt-get install -y -q --no-install-recommends $$missing; \
	fi

# The venv sees Debian's dolfinx through --system-site-packages; our package is installed
# editable, and PyPI gives only what Debian lacks (Debian 12: requirements-pypi.txt). Rebuilt
# only when those files change or the venv is missing.
$(VENV)/.installed: pyproject.toml requirements-pypi.txt Makefile | apt
	@[ -x $(PY) ] && $(PY) -c "import dolfinx" 2>/dev/null || /usr/bin/python3 -m venv --system-site-packages $(VENV)
	$(PY) -m pip install --quiet --no-build-isolation --no-deps -e .
	$(if $(PYPI_REQUIREMENTS),$(PY) -m pip install --quiet -r $(PYPI_REQUIREMENTS))
	@touch $@

demo: setup
	$(MPIRUN) $(VENV)/bin/fenics-rolling run --out $(DEMO_OUT) --force
	$(VENV)/bin/fenics-rolling plot $(DEMO_OUT)

test: setup
	$(PYTEST_SERIAL) tests
	$(MPIRUN) $(PY) -m pytest -q -p no:xdist -m mpi tests

test-serial: setup
	$(PYTEST_SERIAL) tests

# The edit loop: serial only, without the slow-marked tests and the files that run whole
# scenes as processes or long drives (docs/verification.md, "The suite"). CI runs `make test`.
QUICK_LEAVES_OUT := test_demos test_steady_crosscheck test_wheel_3d test_hard_kill test_carter \
	test_work_precision test_stability_map
test-quick: setup
	$(PYTEST_SERIAL) -m "not slow" $(foreach f,$(QUICK_LEAVES_OUT),--ignore=tests/$(f).py) tests

# The docs (docs/*.md and the demos rendered) as HTML with Debian's Sphinx and MyST, into
# docs/_build/html; a warning (a broken link among the pages) fails it.
DOC_PACKAGES := python3-sphinx python3-myst-parser
docs: setup
	@$(MAKE) --no-print-directory apt PACKAGES="$(DOC_PACKAGES)"
	/usr/bin/python3 docs/render_demos.py
	/usr/bin/python3 -m sphinx -W --keep-going -n -q -b html docs docs/_build/html
	@echo "the docs are in docs/_build/html/index.html"

benchmark: setup
	$(PY) benchmarks/bench_targets.py
	$(PY) benchmarks/bench_default.py
	$(PY) benchmarks/bench_linear_vs_nonlinear.py
	$(PY) benchmarks/bench_3d_scaling.py
	$(PY) benchmarks/bench_fast_spin.py

# The speed-accuracy study (a few minutes each; drop --quick for the night-long full mode).
study: setup
	$(PY) studies/work_precision.py --quick --force
	$(PY) studies/stability_map.py --quick --force
	$(PY) studies/vibrations.py --quick --force
	$(PY) studies/regularisation.py --quick --force

clean:
	rm -rf $(VENV) results *.egg-info
