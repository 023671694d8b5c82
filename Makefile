# Two commands on a fresh machine: `make run` and `make test`. Both create .venv when missing.
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed
WORLD ?= worlds/explore.toml

.PHONY: run test bench docs venv clean viewer-check

$(STAMP): pyproject.toml
	@test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet -e '.[test]'
	@touch $(STAMP)

venv: $(STAMP)

run: $(STAMP)
	$(BIN)/xperience run $(WORLD)

test: $(STAMP)
	$(BIN)/python -m pytest

bench: $(STAMP)
	$(BIN)/xperience bench sim

# Short recordings of look, explore and carry opened in the web viewer in headless Chromium (apt-get install chromium);
# screenshots in recordings/screenshots/.
VIEWER_RUNS := recordings/viewer/look.rrd recordings/viewer/explore.rrd recordings/viewer/carry.rrd
viewer-check: $(STAMP)
	$(BIN)/python -m pip install --quiet -e '.[viewer]'
	$(BIN)/xperience run worlds/tabletop.toml --out recordings/viewer/look.rrd --max-sim-s 3 || true
	$(BIN)/xperience run worlds/explore.toml --out recordings/viewer/explore.rrd --max-sim-s 12 || true
	$(BIN)/xperience run worlds/carry_bar.toml --out recordings/viewer/carry.rrd --max-sim-s 6 || true
	$(BIN)/python -m tests.viewer_check $(VIEWER_RUNS) --out recordings/screenshots

docs: $(STAMP)
	$(BIN)/python -m app.docs

clean:
	rm -rf $(VENV) build *.egg-info .pytest_cache
