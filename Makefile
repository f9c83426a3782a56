# The two commands of the README, for a fresh machine:
#   make book   set up, fetch the data, execute every notebook, build the HTML book
#   make test   set up, fetch the data, run the tests
# Options: QUICK=1 (the quick variant of every notebook), N_JOBS=2 (processes of a notebook's
#          experiments), NOTEBOOK_JOBS=2 (the chapters of stacked networks beside the others; 1: one after the other),
#          FRESH=1 (forget cached experiment results first; they are keyed by data,
#          settings and code anyway), TOPICUTILS_DATA=/path/to/dataset (use a local copy),
#          PARAMS="-p N_SEEDS 2" (more parameters for every notebook),
#          DASK_SCHEDULER=tcp://host:8786 (compute the experiments on a Dask cluster).

PYTHON ?= python3
VENV ?= .venv
QUICK ?= 0
FRESH ?= 0
N_JOBS ?=
NOTEBOOK_JOBS ?= 2
PYTEST_ARGS ?=

BIN := $(abspath $(VENV))/bin
export PATH := $(BIN):$(PATH)
STAMP := $(VENV)/.installed
PARAMS ?=
DASK_SCHEDULER ?=
ifneq ($(DASK_SCHEDULER),)
export TOPICUTILS_SCHEDULER := $(DASK_SCHEDULER)
endif
EXECUTE_FLAGS := $(if $(filter 1 true yes,$(QUICK)),--quick) $(if $(N_JOBS),--n-jobs $(N_JOBS)) \
                 --jobs $(NOTEBOOK_JOBS) $(PARAMS)

.PHONY: book notebooks html data bytecode test benchmark lab clean espeak

# uv installs the pinned set in a fraction of pip's time (its downloads run in parallel)
UV := uv==0.13.15

$(STAMP): requirements.txt pyproject.toml
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip "$(UV)"
	# torch first, pinned, on its own and by pip, which takes the CPU build where one lies on
	# disk: an open range would pull a multi-GB CUDA build (uv then finds the pin met); with
	# ninja, and its dependencies at our pins, all that the compiled recurrence's build needs
	$(BIN)/python -m pip install --quiet -c requirements.txt "$$(grep -E '^torch==' requirements.txt)" \
	    "$$(grep -E '^ninja==' requirements.txt)"
	# the compiled LSTM/GRU recurrence (g++, on one core) is built while uv
	# installs the rest, then loaded once more, which builds it now if that first try could not.
	# --compile-bytecode: uv writes no .pyc by default, and where PYTHONDONTWRITEBYTECODE is set
	# (as on this project's machines) no import writes one either, so every kernel, worker and test
	# process would compile scikit-learn, SciPy and pandas from source again, seconds each
	$(BIN)/python -m topicutils.models.nn.fused_recurrent > $(VENV)/recurrence-build.log 2>&1 & build=$$!; \
	UV_LINK_MODE=copy $(BIN)/python -m uv pip install --quiet --compile-bytecode --python $(BIN)/python \
	    -r requirements.txt && \
	UV_LINK_MODE=copy $(BIN)/python -m uv pip install --quiet --python $(BIN)/python --no-deps -e .; \
	installed=$$?; wait $$build; exit $$installed
	$(BIN)/python -m topicutils.models.nn.fused_recurrent
	touch $@

# topicutils' bytecode, written once: where PYTHONDONTWRITEBYTECODE is set no import writes it, and every
# kernel, worker and test process would compile the package from source again
bytecode: $(STAMP)
	$(BIN)/python -m compileall -q topicutils

data: $(STAMP) bytecode
ifdef TOPICUTILS_DATA
	$(BIN)/python -m topicutils.data.fetch --check "$(TOPICUTILS_DATA)"
else
	$(BIN)/python -m topicutils.data.fetch
endif

notebooks: data espeak
	$(if $(filter 1 true yes,$(FRESH)),rm -rf .cache/experiments)
	$(BIN)/python -m topicutils.report.execute $(EXECUTE_FLAGS)

html: $(STAMP)
	$(BIN)/jupyter-book build . --path-output book -W -n --keep-going
	@echo "Open book/_build/html/index.html in a browser."

book: notebooks
	$(MAKE) html

# espeak-ng synthesises the speech the extraction tests record (Debian's package)
espeak:
	@command -v espeak-ng >/dev/null || { apt-get update -qq && apt-get install -y -qq espeak-ng; } \
	  || { echo "install espeak-ng (Debian: apt-get install espeak-ng) for the extraction tests"; exit 1; }

# two workers; the tests of a file that share a module fixture (the notebook tests: one cache) on one
test: data espeak
	$(BIN)/python -m pytest -n 2 --dist loadgroup $(PYTEST_ARGS)

benchmark: data
	$(BIN)/python benchmarks/book.py --render $(if $(filter 1 true yes,$(QUICK)),--quick)

lab: data
	$(BIN)/jupyter lab notebooks/

clean:
	rm -rf book/_build book/notebooks results .cache
