# Every target creates .venv and installs the package when it is missing.
PY ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed

.PHONY: all reproduce wingbeat figures schema-doc summary-doc test lint format bench clean

# The main job: the seed's whole MIMIC pipeline (gait and pitch-gain optimisation, flights,
# figures, report) -> results/reproduce/report.md
all: reproduce

# the kernels compile once, in two processes at a time, before the runs that need them
# (aerobat/warmup.py; about 2 s when numba's cache is warm)
WARMUP := $(BIN)/python -m aerobat.warmup

reproduce: $(STAMP)
	$(WARMUP)
	$(BIN)/aerobat reproduce --design mimic --out results/reproduce

# In two steps: the package's own dependencies (pyproject's [project] dependencies) first,
# then the kernels compile from src/ (the warm-up, its log in .venv/warmup.log) while the
# package and its extras install (niced: the rollout's compile is the longest step)
$(STAMP): pyproject.toml
	test -x $(BIN)/python || $(PY) -m venv $(VENV)
	$(BIN)/python -c "import tomllib; print(*tomllib.load(open('pyproject.toml', 'rb'))['project']['dependencies'], sep='\n')" > $(VENV)/core-requirements.txt
	$(BIN)/python -m pip install --quiet -r $(VENV)/core-requirements.txt
	PYTHONPATH=src $(WARMUP) > $(VENV)/warmup.log 2>&1 & warm=$$!; \
	nice -n 10 $(BIN)/python -m pip install --quiet -e '.[dev,ray,anim,gym]'; installed=$$?; \
	wait $$warm; warmed=$$?; cat $(VENV)/warmup.log; \
	test $$installed -eq 0 && test $$warmed -eq 0
	touch $(STAMP)

# The wingbeat cycle of the mimic design (seed Fig. 2C).
wingbeat: $(STAMP)
	$(BIN)/aerobat plot wingbeat --design mimic --out results/wingbeat_mimic.png --force

# The figures committed under docs/ (regenerate on purpose: --force replaces them). The
# flights fly the seed's gait; the closed loop uses KC_SYNTH, the K_c that `aerobat reproduce
# --quick` synthesised for it before the refined synthesis (docs/stability.md), kept so the
# committed animation stays the flight the README describes.
SEED_GAIT := --fdc l3b=7.8 --fdc l3c=10.5 --fdc l8b=6.2 --fdc l10b=7.2
KC_SYNTH := -0.0952,-0.0029,0.0989,-0.1486
GIF := --view 3d --follow --forces --speed 0.5 --fps 20 --size 400x304 --force
# The attitude law's gain about the seed's gait (docs/attitude.md; about 2 min): synthesised
# once and reused while the file is there (remove it to synthesise again); the crosswind
# flight starts at its θ_y,ref, read from the file
ATT_GAIN := results/attitude_gain.json
ATT_PITCH = $$($(BIN)/python -c "import json; print(json.load(open('$(ATT_GAIN)'))['reference']['pitch_deg'])")
$(ATT_GAIN): | $(STAMP)
	$(BIN)/aerobat synthesize attitude --design mimic $(SEED_GAIT) --pitch-deg 33 --out $@ --force
figures: $(STAMP) $(ATT_GAIN)
	$(BIN)/aerobat plot wingbeat --design mimic --out docs/figures/wingbeat_mimic.png --force
	$(BIN)/aerobat plot wingbeat --design ks7 --out docs/figures/wingbeat_ks7.png --force
	$(BIN)/aerobat plot wingbeat --design examples/designs/oneloop.toml --out docs/figures/wingbeat_oneloop.png --force
	$(BIN)/aerobat plot sensitivity --design mimic --out docs/figures/sensitivity_mimic.png --force
	$(BIN)/aerobat plot sensitivity --design ks7 --out docs/figures/sensitivity_ks7.png --force
	$(BIN)/aerobat simulate --design mimic --t-end 4 --pitch-deg 33 $(SEED_GAIT) --out results/flight_mimic.h5 --force
	$(BIN)/aerobat plot flight results/flight_mimic.h5 --out docs/figures/flight_mimic.png --force
	$(BIN)/aerobat animate results/flight_mimic.h5 --out docs/figures/flight_seed_gait_open.gif $(GIF)
	$(BIN)/aerobat simulate --design mimic --t-end 4 --pitch-deg 33 $(SEED_GAIT) --controller pitch \
	    --pitch-ref-deg 33 --kc-mm-per-deg $(KC_SYNTH) --out results/flight_mimic_kc.h5 --force
	$(BIN)/aerobat animate results/flight_mimic_kc.h5 --out docs/figures/flight_pitch_kc.gif $(GIF)
	$(BIN)/aerobat simulate --design mimic --controller attitude --gains $(ATT_GAIN) --roll-deg 10 \
	    --yaw-rate 1 --wind-ms -2,0.5,0 --pitch-deg $(ATT_PITCH) --t-end 10 \
	    --out results/flight_attitude_crosswind.h5 --force
	$(BIN)/aerobat animate results/flight_attitude_crosswind.h5 --out docs/figures/attitude_crosswind.gif $(GIF)

# The design and settings schema reference, generated from the pydantic models (a test checks
# that the committed file is what the code generates).
schema-doc: $(STAMP)
	$(BIN)/python -c "from aerobat.design import schema_reference; print(schema_reference(), end='')" > docs/design-schema.md

summary-doc: $(STAMP)
	$(BIN)/python -c "from aerobat.summary import summary_reference; print(summary_reference(), end='')" > docs/pipeline-summary.md

bench: $(STAMP)
	$(BIN)/python benchmarks/bench_sim.py

test: $(STAMP)
	$(BIN)/ruff check src tests tools benchmarks examples
	$(BIN)/ruff format --check src tests tools benchmarks examples
	$(WARMUP)
	$(BIN)/python -m pytest -q -n 2 --dist loadfile --no-loadscope-reorder

lint: $(STAMP)
	$(BIN)/ruff check src tests tools benchmarks examples
	$(BIN)/ruff format --check src tests tools benchmarks examples

format: $(STAMP)
	$(BIN)/ruff format src tests tools benchmarks examples
	$(BIN)/ruff check --fix src tests tools benchmarks examples

clean:
	rm -rf $(VENV) .pytest_cache build *.egg-info src/*.egg-info
