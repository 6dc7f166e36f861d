# fogvo: one-command set-up, build, test, bench and demo.
# libtorch is the torch==$(TORCH_VERSION) wheel from the Python package registry, installed into .venv and
# linked as ./libtorch (found by .cargo/config.toml at build time and through a RUNPATH at run time).

PYTHON ?= python3
CARGO ?= cargo
VENV := .venv
VPY := $(VENV)/bin/python
TORCH_VERSION := 2.11.0
TORCHVISION_VERSION := 0.26.0
STAMP := $(VENV)/.fogvo-torch-$(TORCH_VERSION)

.PHONY: all setup build test lint fmt bench demo reproduce-synthetic clean

all: build

setup: $(STAMP) libtorch/lib

# Creates the venv and installs the pinned torch (and torchvision, used by the parity tests) only if missing.
$(STAMP):
	@test -x $(VPY) || $(PYTHON) -m venv $(VENV)
	@if $(VPY) -c "import torch, torchvision, numpy, safetensors, sys; sys.exit(0 if torch.__version__.split('+')[0] == '$(TORCH_VERSION)' and torchvision.__version__.split('+')[0] == '$(TORCHVISION_VERSION)' else 1)" 2>/dev/null; then \
		echo "torch $(TORCH_VERSION) already in $(VENV)"; \
	else \
		echo "installing torch==$(TORCH_VERSION) torchvision==$(TORCHVISION_VERSION) into $(VENV) (a few GB, once)"; \
		$(VPY) -m pip install --disable-pip-version-check --quiet torch==$(TORCH_VERSION) torchvision==$(TORCHVISION_VERSION) numpy safetensors; \
	fi
	@touch $@

libtorch/lib: $(STAMP)
	@ln -sfn "$$($(VPY) -c 'import os, torch; print(os.path.relpath(os.path.dirname(torch.__file__)))')" libtorch
	@test -d libtorch/lib && echo "libtorch -> $$(readlink libtorch)"

build: setup
	$(CARGO) build --release --bins

# Doc-test binaries are linked by rustdoc in a temporary folder, where the $$ORIGIN RUNPATH of
# .cargo/config.toml cannot reach ./libtorch: give them an absolute one (rustdoc flags do not rebuild anything).
DOC_RPATH := -C link-arg=-Wl,-rpath,$(CURDIR)/libtorch/lib

test: setup
	RUSTDOCFLAGS="$(DOC_RPATH)" $(CARGO) test --workspace --release

lint: setup
	$(CARGO) fmt --all --check
	$(CARGO) clippy --workspace --all-targets --release -- -D warnings

fmt:
	$(CARGO) fmt --all

bench: setup
	$(CARGO) bench --workspace

# `make demo`: render a small embedded world (11 sequences x 80 frames at 64x192) if absent, train the
# complete method with tiny networks on the CPU (configs/demo.toml), evaluate it beside two trivial
# baselines and write runs/demo/report.md (tables, plots).
REPRO := ./target/release/repro
DEMO_DATA := data/demo
DEMO_OUT := runs/demo

demo: build
	@test -f $(DEMO_DATA)/manifest.json || $(REPRO) synth --out $(DEMO_DATA) --sequences 11 --frames 80 --size 64x192 --quiet
	$(REPRO) ablation --configs configs --variants demo --data $(DEMO_DATA) --out $(DEMO_OUT) --device cpu --baselines --quiet
	@echo "demo report: $(DEMO_OUT)/report.md"

# `make reproduce-synthetic`: the five ablation variants on the embedded world at 128x416 (data/synth,
# 11 sequences x 300 frames); resumable (rerun to continue). On CPU (the default) every variant takes its
# sizes and schedule from configs/synthetic-cpu.toml (small networks, 1500 steps) and only its [method]
# from configs/<variant>.toml; PAPER=1 trains the paper-size networks of configs/<variant>.toml instead
# (20000 steps; meant for a GPU, DEVICE=cuda). SYNTH_STEPS=N overrides the number of steps.
SYNTH_DATA := data/synth
SYNTH_OUT := runs/synthetic
SYNTH_STEPS ?=
DEVICE ?= auto
PAPER ?=
SYNTH_BASE := $(if $(PAPER),,--base configs/synthetic-cpu.toml)

reproduce-synthetic: build
	@test -f $(SYNTH_DATA)/manifest.json || $(REPRO) synth --out $(SYNTH_DATA) --sequences 11 --frames 300 --size 128x416
	$(REPRO) ablation --configs configs $(SYNTH_BASE) --data $(SYNTH_DATA) --out $(SYNTH_OUT) --device $(DEVICE) --baselines --resume --quiet $(if $(SYNTH_STEPS),--steps $(SYNTH_STEPS))
	@echo "tables: $(SYNTH_OUT)/tables.md, report: $(SYNTH_OUT)/report.md"

clean:
	$(CARGO) clean
