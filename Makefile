# fogvo: one-command set-up, build, test, bench and demo.
# libtorch is the torch==$(TORCH_VERSION) wheel from the Python package registry, installed into .venv and
# linked as ./libtorch (found by .cargo/config.toml at build time and through a RUNPATH at run time).

PYTHON ?= python3
CARGO ?= cargo
VENV := .venv
VPY := $(VENV)/bin/python
TORCH_VERSION := 2.11.0
TORCHVISION_VERSION := 0.26.0
# The stamp names what the venv holds: a new name makes existing venvs install what was added.
STAMP := $(VENV)/.fogvo-torch-$(TORCH_VERSION)-onnx

.PHONY: all setup build test examples publish-check lint fmt bench demo reproduce-synthetic clean

all: build

setup: $(STAMP) libtorch/lib

# Creates the venv and installs the pinned torch (and torchvision, used by the parity tests) only if missing,
# with onnx, onnxscript and onnxruntime for `repro export` (torch.onnx's exporter and the ONNX Runtime check).
$(STAMP):
	@test -x $(VPY) || $(PYTHON) -m venv $(VENV)
	@if $(VPY) -c "import torch, torchvision, numpy, safetensors, onnx, onnxscript, onnxruntime, sys; sys.exit(0 if torch.__version__.split('+')[0] == '$(TORCH_VERSION)' and torchvision.__version__.split('+')[0] == '$(TORCHVISION_VERSION)' else 1)" 2>/dev/null; then \
		echo "torch $(TORCH_VERSION) already in $(VENV)"; \
	else \
		echo "installing torch==$(TORCH_VERSION) torchvision==$(TORCHVISION_VERSION) into $(VENV) (a few GB, once)"; \
		$(VPY) -m pip install --disable-pip-version-check --quiet torch==$(TORCH_VERSION) torchvision==$(TORCHVISION_VERSION) numpy safetensors onnx onnxscript onnxruntime; \
	fi
	@touch $@

libtorch/lib: $(STAMP)
	@ln -sfn "$$($(VPY) -c 'import os, torch; print(os.path.relpath(os.path.dirname(torch.__file__)))')" libtorch
	@test -d libtorch/lib && echo "libtorch -> $$(readlink libtorch)"

# fogvo-metrics' `cli` feature (off by default for library users) builds the fogvo-eval binary.
build: setup
	$(CARGO) build --release --bins --features fogvo-metrics/cli

# Doc-test binaries are linked by rustdoc in a temporary folder, where the $$ORIGIN RUNPATH of
# .cargo/config.toml cannot reach ./libtorch: give them an absolute one (rustdoc flags do not rebuild anything).
DOC_RPATH := -C link-arg=-Wl,-rpath,$(CURDIR)/libtorch/lib

# `cargo test` also builds every crate's examples (target/release/examples/); running them takes about 20 s
# (mostly loading libtorch, four times), so `make test` runs them too.
EXAMPLES := reconstruct_kitti loss_terms fog_frame depth_from_safetensors score_trajectory

test: setup
	RUSTDOCFLAGS="$(DOC_RPATH)" $(CARGO) test --workspace --release
	@$(MAKE) --no-print-directory run-examples

# `make examples`: builds and runs one example per crate (crates/*/examples/).
examples: setup
	$(CARGO) build --release --workspace --examples
	@$(MAKE) --no-print-directory run-examples

.PHONY: run-examples
run-examples:
	@set -e; for e in $(EXAMPLES); do echo "== example $$e"; ./target/release/examples/$$e; done

# `make publish-check`: packages the five library crates as crates.io would take them and builds each
# from its package alone (`cargo publish --workspace --dry-run`: siblings resolve from the packages made
# in the same run, so the crates need not be on crates.io yet; repro and the tests are publish = false).
# Not in .ci/run: the verification builds every dependency again in the dev profile (19 min cold on the
# shared 2-core dev machine).
publish-check: setup
	$(CARGO) publish --workspace --dry-run --allow-dirty

lint: setup
	$(CARGO) fmt --all --check
	$(CARGO) clippy --workspace --all-targets --release -- -D warnings

fmt:
	$(CARGO) fmt --all

bench: setup
	$(CARGO) bench --workspace

# `make demo`: render the embedded world driven along KITTI's trajectories (the first 300 frames of each of
# 00-10 at 64x192, KITTI-like light, fog beta 0.02, the tent antialiasing: at 64x192 it leaves 10 % less
# photometric residual than the faster quincunx default, docs/SYNTH.md "Speed") if absent, train the
# complete method with tiny networks on the CPU (configs/demo.toml), evaluate it (its networks alone, with
# its rotations refined photometrically: --refine-pose, and with test-time flip averaging: --flip-average)
# beside two trivial baselines and write runs/demo/report.md (tables, plots).
REPRO := ./target/release/repro
DEMO_DATA := data/demo-kitti
DEMO_OUT := runs/demo

demo: build
	$(REPRO) synth --out $(DEMO_DATA) --trajectory kitti --frames 300 --size 64x192 --antialias tent --quiet
	$(REPRO) ablation --configs configs --variants demo --data $(DEMO_DATA) --out $(DEMO_OUT) --device cpu --baselines --refine-pose 50 --flip-average --quiet
	@echo "demo report: $(DEMO_OUT)/report.md"

# `make reproduce-synthetic`: the five ablation variants on the embedded KITTI-trajectory world, resumable
# (rerun to continue), into $(SYNTH_OUT).
# - PRESET=cpu64 (the default on CPU): every variant takes its sizes, schedule and recipe from
#   configs/cpu64.toml and only its [method] and [loss] from configs/<variant>.toml: tiny networks at
#   64x192 on the whole trajectories (data/full64, 23,201 frames), 2400 steps, about 20-40 min per variant
#   beside a second run (docs/RESULTS.md sections P-T measured this setup).
# - PRESET=cpu128: configs/synthetic-cpu.toml, 128x416 on the first 300 frames of 00-10 (data/synth), 600 steps.
# - PAPER=1: the paper-size networks of configs/<variant>.toml at 128x416 on data/synth (20000 steps; meant
#   for a GPU, DEVICE=cuda).
# SYNTH_STEPS=N overrides the number of steps. SEEDS="0 1 2" trains the ablation once per seed (into
# $(SYNTH_OUT)/seed-N) and writes Tables 1 and 3 over the seeds, with the variants' seed-paired ordering,
# to $(SYNTH_OUT)/seeds (`repro seeds`).
PRESET ?= cpu64
SYNTH_STEPS ?=
DEVICE ?= auto
PAPER ?=
SEEDS ?=
ifneq ($(strip $(PAPER)),)
SYNTH_DATA := data/synth
SYNTH_RENDER := --frames 300 --size 128x416
SYNTH_BASE :=
SYNTH_OUT := runs/synthetic-paper
else ifeq ($(PRESET),cpu128)
SYNTH_DATA := data/synth
SYNTH_RENDER := --frames 300 --size 128x416
SYNTH_BASE := --base configs/synthetic-cpu.toml
SYNTH_OUT := runs/synthetic-cpu128
else ifeq ($(PRESET),cpu64)
SYNTH_DATA := data/full64
SYNTH_RENDER := --size 64x192 --antialias tent
SYNTH_BASE := --base configs/cpu64.toml --base-recipe
SYNTH_OUT := runs/synthetic-cpu64
else
$(error PRESET=$(PRESET): use cpu64 or cpu128)
endif
SYNTH_ABLATION := $(REPRO) ablation --configs configs $(SYNTH_BASE) --data $(SYNTH_DATA) --device $(DEVICE) --baselines --refine-pose 50 --flip-average --resume --quiet $(if $(SYNTH_STEPS),--steps $(SYNTH_STEPS))

reproduce-synthetic: build
	$(REPRO) synth --out $(SYNTH_DATA) --trajectory kitti $(SYNTH_RENDER)
ifeq ($(strip $(SEEDS)),)
	$(SYNTH_ABLATION) --out $(SYNTH_OUT)
	@echo "tables: $(SYNTH_OUT)/tables.md, report: $(SYNTH_OUT)/report.md"
else
	@set -e; for s in $(SEEDS); do echo "== seed $$s"; $(SYNTH_ABLATION) --seed $$s --out $(SYNTH_OUT)/seed-$$s; done
	$(REPRO) seeds $(foreach s,$(SEEDS),--tables $(SYNTH_OUT)/seed-$(s)) --out $(SYNTH_OUT)/seeds
	@echo "over seeds: $(SYNTH_OUT)/seeds/seeds.md; each seed: $(SYNTH_OUT)/seed-N/report.md"
endif

clean:
	$(CARGO) clean
