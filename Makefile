# ndoarm: `make demo` and `make test` each create .venv if missing and install the project first.
PYTHON ?= python3
VENV   := .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.installed

.PHONY: demo test unit hil hil-full lint format bench bench-hil clean install

$(STAMP): pyproject.toml
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -e '.[test]'
	touch $(STAMP)

install: $(STAMP)

demo: $(STAMP)
	$(BIN)/python -m ndoarm.demo out/demo

lint: $(STAMP)
	$(BIN)/ruff check src tests bench
	$(BIN)/ruff format --check src tests bench

format: $(STAMP)
	$(BIN)/ruff format src tests bench
	$(BIN)/ruff check --fix src tests bench

# the whole suite: lint, unit + integration tests, then the HIL gate on a real SocketCAN bus (native
# vcan0, else inside a qemu guest: tools/hil.sh): each behaviour over the bus once
test: lint
	$(BIN)/python -m pytest --ignore=tests/hil
	bash tools/hil.sh

unit: lint
	$(BIN)/python -m pytest --ignore=tests/hil

hil: $(STAMP)
	bash tools/hil.sh

# the HIL experiments (the laws compared over the bus on the whole paper trajectory): not in `make test`;
# run them whenever the controller, the plant, the codec or the loop changes, and keep
# out/hil-full/results.md as docs/results/<date>-hil-full.md (tools/hil-full-due.sh reads it)
hil-full: $(STAMP)
	bash tools/hil.sh --full

bench: $(STAMP)
	$(BIN)/python bench/bench_controller.py
	$(BIN)/python bench/bench_codec.py
	$(BIN)/python bench/bench_feedback.py
	$(BIN)/python bench/bench_offline.py
	$(BIN)/python bench/bench_loop.py

# the cycle's frames over a real SocketCAN bus (bench/bench_socketcan.py): natively on vcan0, else in the
# qemu guest of tools/vcan-guest.sh (emulated: compare its ratios, not its times)
bench-hil: $(STAMP)
	if [ -e /sys/class/net/vcan0 ]; then $(BIN)/python bench/bench_socketcan.py; \
	else VM_TIMEOUT=1800 bash tools/vcan-guest.sh -- sh -c "exec $(BIN)/python bench/bench_socketcan.py"; fi

clean:
	rm -rf $(VENV) out .pytest_cache .ruff_cache
