# Every target creates .venv and installs the package when it is missing.
PY ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed

.PHONY: all reproduce wingbeat figures test lint format bench clean

# The main job: the seed's whole MIMIC pipeline (gait and pitch-gain optimisation, flights,
# figures, report) -> results/reproduce/report.md
all: reproduce

reproduce: $(STAMP)
	$(BIN)/aerobat reproduce --design mimic --out results/reproduce

$(STAMP): pyproject.toml
	test -x $(BIN)/python || $(PY) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -e '.[dev,ray,anim,gym]'
	touch $(STAMP)

# The wingbeat cycle of the mimic design (seed Fig. 2C).
wingbeat: $(STAMP)
	$(BIN)/aerobat plot wingbeat --design mimic --out results/wingbeat_mimic.png

# The figures committed under docs/ (regenerate on purpose).
figures: $(STAMP)
	$(BIN)/aerobat plot wingbeat --design mimic --out docs/figures/wingbeat_mimic.png
	$(BIN)/aerobat plot wingbeat --design ks7 --out docs/figures/wingbeat_ks7.png
	$(BIN)/aerobat plot sensitivity --design mimic --out docs/figures/sensitivity_mimic.png
	$(BIN)/aerobat plot sensitivity --design ks7 --out docs/figures/sensitivity_ks7.png
	$(BIN)/aerobat simulate --design mimic --t-end 4 --pitch-deg 33 --out results/flight_mimic.h5 --force
	$(BIN)/aerobat plot flight results/flight_mimic.h5 --out docs/figures/flight_mimic.png

bench: $(STAMP)
	$(BIN)/python benchmarks/bench_sim.py

test: $(STAMP)
	$(BIN)/ruff check src tests tools benchmarks examples
	$(BIN)/ruff format --check src tests tools benchmarks examples
	$(BIN)/python -m pytest -q

lint: $(STAMP)
	$(BIN)/ruff check src tests tools benchmarks examples
	$(BIN)/ruff format --check src tests tools benchmarks examples

format: $(STAMP)
	$(BIN)/ruff format src tests tools benchmarks examples
	$(BIN)/ruff check --fix src tests tools benchmarks examples

clean:
	rm -rf $(VENV) .pytest_cache build *.egg-info src/*.egg-info
