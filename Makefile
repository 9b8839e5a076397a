# zpt-kit: two commands set everything up on a fresh machine.
#   make reproduce   data, checkpoints, tables (PRESET=fast by default, PRESET=full for paper scale)
#   make test        lint (ruff), unit tests, every notebook under nbval
#   make data        one dataset (SET=motions) or all of them, PRESET=fast|full, WORKERS=N processes
#   make lab         JupyterLab on the notebooks
PRESET ?= fast
export ZPT_PRESET := $(PRESET)
PY := .venv/bin/python
STAMP := .venv/.installed

SET ?= all
WORKERS ?= 1

.PHONY: reproduce test lab venv data clean-data

venv: $(STAMP)

# The venv is rebuilt whenever the pins change. torch is pinned to the CPU wheel on disk.
$(STAMP): requirements.txt pyproject.toml
	test -x $(PY) || python3 -m venv .venv
	$(PY) -m pip install -q --upgrade pip
	$(PY) -m pip install -q -r requirements.txt
	$(PY) -m pip install -q --no-deps -e .
	$(PY) -m ipykernel install --sys-prefix --name python3 >/dev/null
	touch $(STAMP)

# One dataset (or all): make data SET=motions PRESET=full [WORKERS=2]
data: $(STAMP)
	$(PY) -m data_gen.build $(SET) --preset $(PRESET) --workers $(WORKERS)

reproduce: $(STAMP)
	$(PY) -m data_gen.build all --preset $(PRESET)
	$(PY) -m zptlib.evaluation.reproduce --preset $(PRESET)

test: $(STAMP)
	$(PY) -m ruff check .
	$(PY) -m ruff format --check .
	$(PY) -m pytest -q tests
	$(PY) -m pytest -q --nbval-lax --nbval-cell-timeout=900 notebooks

# JupyterLab on the notebooks. Plain `make lab` serves on localhost and opens a browser; for a remote
# machine (docs/remote_lab.md): `make lab PORT=8888` (an ssh tunnel: no browser, fail if the port is
# taken rather than silently take the next one), `make lab HOST=0.0.0.0 PORT=8888` (a container's
# published port), LAB_ARGS='--allow-root' for more jupyter lab options. HOST and PORT count only on
# make's command line: tcsh exports HOST (the machine's name) and many hosts export PORT.
LAB_HOST = $(if $(filter command line,$(origin HOST)),$(HOST))
LAB_PORT = $(if $(filter command line,$(origin PORT)),$(PORT))
lab: $(STAMP)
	.venv/bin/jupyter lab notebooks $(if $(LAB_HOST),--ip=$(LAB_HOST)) \
		$(if $(LAB_PORT),--port=$(LAB_PORT) --ServerApp.port_retries=0) \
		$(if $(LAB_HOST)$(LAB_PORT),--no-browser) $(LAB_ARGS)

clean-data:
	rm -rf data
