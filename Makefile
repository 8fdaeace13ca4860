# PixTrack-rs — every entry point a user needs. `make help` lists them.
SHELL := /bin/bash
.DEFAULT_GOAL := help

# Data: $YCB_ROOT, else ../shared/ycb (developers, CI). Never copied into the repo.
YCB_ROOT ?= $(if $(wildcard ../shared/ycb/models),$(abspath ../shared/ycb),)
export YCB_ROOT
VENV   := .venv
PY     := $(VENV)/bin/python
CARGO  ?= cargo
# the release binary, wherever cargo puts it (CARGO_TARGET_DIR is honoured)
RELEASE_BIN := $(or $(CARGO_TARGET_DIR),target)/release/pixtrack
APT_PKGS := libosmesa6 libllvm19 mesa-vulkan-drivers fonts-dejavu-core
# open3d-cpu (the icp baseline) loads these
APT_PKGS += libusb-1.0-0 libgl1 libegl1 libgomp1
export PYOPENGL_PLATFORM ?= osmesa
OBJ    ?= 006_mustard_bottle
# what `make demo` says its steps take (measured: /usr/bin/time make demo on fresh clones, 2 cores shared with other
# jobs: build 432 s and demo 55 s at load 5 falling to 2; build 1230 and 1279 s, demo 276 and 262 s at load 7-20)
DEMO_BUILD_TIME := 7 min at load 2-5 on 2 cores, 21 min at load 7-20
DEMO_RUN_TIME := 1 min at load 2-5 on 2 cores, 4.5 min at load 7-20

.PHONY: help setup setup-apt setup-venv build build-release test test-rust test-python demo fetch-ycb check-data cluster-test memory python

help: ## list the targets
	@grep -E '^[a-z-]+:.*## ' $(MAKEFILE_LIST) | sed -E 's/:.*## /\t/' | column -t -s $$'\t'

setup: setup-apt setup-venv build ## install what is missing: apt packages (as root), .venv, the workspace build

setup-apt: ## apt packages the renderers and plots need (osmesa, llvm19, vulkan software driver, a TrueType font), only those missing
	@missing=$$(for p in $(APT_PKGS); do dpkg -s $$p >/dev/null 2>&1 || echo -n "$$p "; done); \
	if [ -n "$$missing" ]; then \
	  if [ "$$(id -u)" = 0 ]; then \
	    echo "setup: installing apt packages: $$missing"; \
	    apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq $$missing >/dev/null; \
	  else echo "setup: missing apt packages: $$missing -- run 'sudo apt-get install $$missing' or make setup as root"; exit 1; fi; \
	fi

setup-venv: $(VENV)/.installed ## the Python venv at .venv from render_scripts/, harness/py/ requirements.txt and features/requirements-runtime.txt (ONNX Runtime)

$(VENV)/.installed: render_scripts/requirements.txt harness/py/requirements.txt features/requirements-runtime.txt python/requirements.txt
	@test -x $(PY) || python3 -m venv $(VENV)
	$(PY) -m pip install -q --disable-pip-version-check -r render_scripts/requirements.txt -r harness/py/requirements.txt \
	  -r features/requirements-runtime.txt -r python/requirements.txt
	@touch $@

# The Python package's crate (python/) has no Rust tests: `make python` builds it, in the release profile only.
RUST_CRATES := --workspace --exclude pixtrack-py
build: ## build the workspace (debug profile, dependencies optimised)
	$(CARGO) build $(RUST_CRATES) --all-targets

build-release: ## build the pixtrack binary with full optimisation
	$(CARGO) build --release --bin pixtrack

# The Python package `pixtrack` (python/: PyO3 bindings, one abi3 wheel for CPython >= 3.9), built by maturin in
# the release profile (sharing the release build's compiled crates) and installed into the venv.
WHEEL_DIR := $(or $(CARGO_TARGET_DIR),target)/wheels
python: setup-venv ## the `pixtrack` Python package (Tracker, render, metrics, ycb) built with maturin and installed into .venv
	@rm -f $(WHEEL_DIR)/pixtrack-*.whl
	$(PY) -m maturin build --release --quiet -m python/Cargo.toml -o $(WHEEL_DIR)
	$(PY) -m pip install -q --disable-pip-version-check --force-reinstall --no-deps $(WHEEL_DIR)/pixtrack-*.whl
	@$(PY) -c 'import pixtrack; print("python: pixtrack", pixtrack.BUILD, "in $(VENV)")'

test: setup test-rust test-python ## every Rust and Python test (what CI runs)

test-rust:
	@$(CARGO) fmt --all --check >/dev/null 2>&1 || { echo "test-rust: the code is not formatted (cargo fmt --all)"; $(CARGO) fmt --all --check | head -20; exit 1; }
	@if $(CARGO) nextest --version >/dev/null 2>&1; then \
	  $(CARGO) nextest run $(RUST_CRATES) --no-fail-fast; \
	else $(CARGO) test $(RUST_CRATES) --no-fail-fast; fi

# python/tests compare the package with the release binary's `pixtrack eval`
test-python: python build-release
	$(PY) -m pytest -q -rs render_scripts/tests harness/py/tests python/tests

# The sharded evaluation on a real Slurm cluster (cluster/test.sh): installs Debian's slurm-wlm and munge where
# missing, starts a single-node cluster under a temporary folder, runs the job array, merges, compares with an
# unsharded run, cancels a task and resubmits, compares again, and removes the cluster (about a minute).
cluster-test: build-release ## sharded eval as a Slurm job array on a throwaway single-node cluster = the unsharded run, also after a cancelled task
	cluster/test.sh $(RELEASE_BIN)

# Memory over a long video (harness/py/peak_rss.py): the peak RSS of eval over MEM_FRAMES frames of a twin video
# against its peak over the first MEM_EARLY, for pixtrack (NeRF template) in RGB-D and RGB and for hold. Renders
# the twin frames and builds the object's NeRF asset where missing (about 10 min of rendering for 2400 frames).
MEM_VIDEO  ?= 0049
MEM_OBJECT ?= 004_sugar_box
MEM_FRAMES ?= 2400
MEM_EARLY  ?= 300
memory: build-release setup-venv ## peak RSS of eval over a $(MEM_FRAMES)-frame twin video vs its first $(MEM_EARLY) frames -> results/memory.md
	@[ -f work/objects/$(MEM_OBJECT)/manifest.json ] || $(MAKE) nerf OBJ=$(MEM_OBJECT)
	$(PY) -m render_scripts.twin --video $(MEM_VIDEO) --frames 1:$(MEM_FRAMES) --out $(TWIN_OUT) $(RS_ROOT_ARG) --quiet
	$(PY) harness/py/peak_rss.py --pixtrack $(RELEASE_BIN) --dataset $(TWIN_OUT) $(if $(YCB_ROOT),--ycb-root $(YCB_ROOT),) \
	  --video $(MEM_VIDEO) --object $(MEM_OBJECT) --frames $(MEM_FRAMES) --early $(MEM_EARLY) --report results/memory.md \
	  --note "Command: \`make memory\`."

check-data: ## say where the YCB data is, or how to get it
	@if [ -z "$(YCB_ROOT)" ] || [ ! -d "$(YCB_ROOT)/models" ]; then \
	  echo "No YCB data: set YCB_ROOT to a folder with models/, poses/, image_sets/ (see README 'Data'),"; \
	  echo "or run 'make fetch-ycb' to download the YCB google_16k meshes from the official YCB site."; exit 1; \
	else echo "YCB data: $(YCB_ROOT)"; fi

fetch-ycb: setup-venv ## download the YCB google_16k models of the 21 YCB-Video objects into $(YCB_DEST)
	$(PY) -m render_scripts.fetch_ycb --dest $(or $(YCB_DEST),work/ycb)

# The demo needs the release binary only (no apt package, no venv). Each step says what it does and how long it
# takes: from a fresh clone the build compiles every dependency once (the part that cannot be avoided; `make test`
# and the other targets reuse it), then the demo runs.
demo: ## the main job on an embedded default (no external data): the release build, then the demo
	@echo "demo: step 1/2: building $(RELEASE_BIN) -- from a fresh clone every dependency is compiled once, the part that cannot be avoided ($(DEMO_BUILD_TIME)); later builds take seconds"
	@s=$$(date +%s); $(MAKE) --no-print-directory build-release || exit 1; echo "demo: built in $$(( $$(date +%s) - s )) s"
	@echo "demo: step 2/2: the demo -- a procedural box, its NeRF trained and baked, 60 frames tracked in RGB and RGB-D ($(DEMO_RUN_TIME))"
	@s=$$(date +%s); $(RELEASE_BIN) demo || exit 1; echo "demo: ran in $$(( $$(date +%s) - s )) s"

# --- render_scripts targets ---
# Synthetic data from render_scripts/ (Python, .venv). Outputs go under work/ (git-ignored); each
# target skips what is already rendered. Override e.g. `make views OBJ=003_cracker_box VIEWS_RENDERER=mitsuba`,
# `make twin TWIN_FRAMES=1:100 TWIN_VIDEOS="0050 0054"`.
VIEWS_RENDERER ?= pyrender
VIEWS_ARGS     ?=
TWIN_OUT       ?= work/twin
TWIN_FRAMES    ?= 1:600
TWIN_ARGS      ?=
# the 15 tracks of our protocol: cracker 0050 0054 0059; sugar 0049 0051 0054; mustard 0050 0052 0046;
# bleach 0051 0054 0055; drill 0050 0054 0056 -> the union of their videos
TWIN_VIDEOS    ?= 0046 0049 0050 0051 0052 0054 0055 0056 0059
RS_ROOT_ARG     = $(if $(YCB_ROOT),--ycb-root $(YCB_ROOT),)
# calibration views of an asset's scale (`pixtrack nerf calibrate`): 40 directions of a rotated test lattice (none
# of them a training or test view), the YCB-Video camera at 640x480, 7.5 bounding-sphere radii away (the twins'
# distance for the mustard bottle), the training views' ambient light
CALIB_VIEWS_ARGS ?= --split test --n-views 40 --seed 7 --distance-factor 7.5 --fx 1066.8 --fy 1067.5 \
  --cx 312.98 --cy 241.31 --width 640 --height 480

.PHONY: views twin twin-overlay

views: setup-venv ## training, test and calibration views of $(OBJ) into work/objects/$(OBJ)/views{,_test,_calib}
	$(PY) -m render_scripts.views --object $(OBJ) --renderer $(VIEWS_RENDERER) --split train \
	  --out work/objects/$(OBJ)/views $(RS_ROOT_ARG) $(VIEWS_ARGS)
	$(PY) -m render_scripts.views --object $(OBJ) --renderer $(VIEWS_RENDERER) --split test \
	  --out work/objects/$(OBJ)/views_test $(RS_ROOT_ARG) $(VIEWS_ARGS)
	$(PY) -m render_scripts.views --object $(OBJ) --renderer $(VIEWS_RENDERER) \
	  --out work/objects/$(OBJ)/views_calib $(RS_ROOT_ARG) $(CALIB_VIEWS_ARGS)

twin: setup-venv ## YCB-Video digital twins of the protocol's videos, frames $(TWIN_FRAMES), into $(TWIN_OUT)
	@for v in $(TWIN_VIDEOS); do \
	  $(PY) -m render_scripts.twin --video $$v --frames $(TWIN_FRAMES) --out $(TWIN_OUT) \
	    $(RS_ROOT_ARG) $(TWIN_ARGS) || exit 1; \
	done

twin-overlay: setup-venv ## twin frame 0050/000629 beside the real one: work/overlay_0050_000629.png
	$(PY) -m render_scripts.overlay --video 0050 --frame 629 --out work/overlay_0050_000629.png $(RS_ROOT_ARG)

.PHONY: noise-check
noise-check: setup-venv ## the twin's depth noise against the real sensor's on 0050/000629 (the sensor model's calibration); NOISE_ARGS go to noise_check
	@[ -n "$(YCB_ROOT)" ] || { echo "noise-check: no YCB data (set YCB_ROOT)"; exit 1; }
	$(PY) -m render_scripts.twin --video 0050 --frames 629 --clean-depth --out work/twin_629 $(RS_ROOT_ARG) --quiet
	$(PY) -m render_scripts.noise_check --real $(YCB_ROOT)/real/0050/000629-depth.png --twin work/twin_629 \
	  --video 0050 --frame 629 $(NOISE_ARGS)

# GT audit of the real clips: each clip's GT refined jointly over its frames (colour edges, depth, a smooth camera
# path, the colour-depth registration; render_scripts/gt_refine.py), checked first on twins of the same frames with
# known errors injected (GT_AUDIT_TWIN_VIDEOS; empty: no check) -> results/gt_audit.md; the refined GT goes to
# $(GT_AUDIT_OUT)/<video>/NNNNNN-gt.json, never over the data.
GT_AUDIT_VIDEOS      ?= 0001,0002,0049
GT_AUDIT_TWIN_VIDEOS ?= 0001 0002 0049
GT_AUDIT_FRAMES      ?= 1:20
GT_AUDIT_OUT         ?= work/gt_refined
GT_AUDIT_ARGS        ?=

.PHONY: gt-audit
gt-audit: setup-venv ## GT audit of the real clips $(GT_AUDIT_VIDEOS), checked first on their twins -> results/gt_audit.md, refined GT in $(GT_AUDIT_OUT)
	@[ -n "$(YCB_ROOT)" ] || { echo "gt-audit: no YCB data (set YCB_ROOT)"; exit 1; }
	@mkdir -p $(GT_AUDIT_OUT)
	@for v in $(GT_AUDIT_TWIN_VIDEOS); do \
	  $(PY) -m render_scripts.gt_refine twin-check --video $$v --frames $(GT_AUDIT_FRAMES) --twin $(GT_AUDIT_OUT)/twin \
	    --json $(GT_AUDIT_OUT)/twin_check_$$v.json $(RS_ROOT_ARG) $(GT_AUDIT_ARGS); rc=$$?; [ $$rc -le 1 ] || exit $$rc; \
	done
	$(PY) -m render_scripts.gt_refine refine --data $(YCB_ROOT)/data --videos $(GT_AUDIT_VIDEOS) \
	  --frames $(GT_AUDIT_FRAMES) --out $(GT_AUDIT_OUT) --report results/gt_audit.md --command "make gt-audit" \
	  $(foreach v,$(GT_AUDIT_TWIN_VIDEOS),--twin-check $(GT_AUDIT_OUT)/twin_check_$(v).json) $(RS_ROOT_ARG) $(GT_AUDIT_ARGS)
# --- end render_scripts targets ---

# --- nerf targets ---
# Object NeRF: `make nerf OBJ=006_mustard_bottle` renders the views (render_scripts' `views` target,
# skipped when already rendered), trains the asset into work/objects/$(OBJ) and evaluates it on the held-out
# views (metrics into the manifest and results/nerf.md). NERF_ARGS go to `pixtrack nerf train` (e.g. --steps 1500).
# The asset goes to $(NERF_DIR)/$(OBJ) (default work/objects/$(OBJ), next to its views), e.g. NERF_DIR=work/nerf_v2.
NERF_ARGS ?=
# per-object defaults when NERF_ARGS is empty: sugar's fine print needs 3000 steps (results/nerf.md)
NERF_ARGS_004_sugar_box ?= --steps 3000
# the master chef can collapses (density gone by step 64) at the default line-of-sight weight 1000; 300 trains
NERF_ARGS_002_master_chef_can ?= --config '{"lambda_sight": 300}'
NERF_DIR  ?= work/objects
NERF_BIN   = $(RELEASE_BIN)
NERF_BENCH_OBJECTS ?= 003_cracker_box 004_sugar_box 006_mustard_bottle 021_bleach_cleanser 035_power_drill
NERF_BENCH_ARGS    ?= --reps 1

.PHONY: nerf nerf-train nerf-calib nerf-eval nerf-points nerf-rebake bench-nerf

nerf: views nerf-train nerf-calib nerf-eval ## views + NeRF asset + scale calibration + held-out evaluation of $(OBJ) into $(NERF_DIR)/$(OBJ)

nerf-train: build-release ## train the NeRF asset of $(OBJ) from work/objects/$(OBJ)/views into $(NERF_DIR)/$(OBJ)
	$(NERF_BIN) nerf train --views work/objects/$(OBJ)/views --out $(NERF_DIR)/$(OBJ) $(or $(NERF_ARGS),$(NERF_ARGS_$(OBJ)))

nerf-calib: build-release setup-venv ## calibrate the scale of $(NERF_DIR)/$(OBJ) on work/objects/$(OBJ)/views_calib (RGB from the GT: no bias along the ray)
	@[ -f work/objects/$(OBJ)/views_calib/transforms.json ] || $(PY) -m render_scripts.views --object $(OBJ) \
	  --renderer $(VIEWS_RENDERER) --out work/objects/$(OBJ)/views_calib $(RS_ROOT_ARG) $(CALIB_VIEWS_ARGS)
	$(NERF_BIN) nerf calibrate --asset $(NERF_DIR)/$(OBJ) --views work/objects/$(OBJ)/views_calib

nerf-eval: build-release ## evaluate $(NERF_DIR)/$(OBJ) on work/objects/$(OBJ)/views_test -> results/nerf.md
	$(NERF_BIN) nerf eval --asset $(NERF_DIR)/$(OBJ) --views work/objects/$(OBJ)/views_test --results results/nerf.md

nerf-points: build-release ## re-select the surface points of $(NERF_DIR)/$(OBJ) from its views with the current code (keeps the NeRF)
	$(NERF_BIN) nerf points --asset $(NERF_DIR)/$(OBJ) --views work/objects/$(OBJ)/views

nerf-rebake: build-release ## re-bake the grid of $(NERF_DIR)/$(OBJ) with the current baking code (keeps the NeRF and the points; grids baked before 14 Dec, eighth session, march at the training step, now half of it)
	$(NERF_BIN) nerf rebake --asset $(NERF_DIR)/$(OBJ)

bench-nerf: build-release ## NeRF benchmarks (medians): box training time to quality; per asset in $(NERF_DIR): load, baked crop render
	$(NERF_BIN) nerf bench $(NERF_BENCH_ARGS)
	@for o in $(NERF_BENCH_OBJECTS); do \
	  if [ -f $(NERF_DIR)/$$o/manifest.json ]; then \
	    $(NERF_BIN) nerf bench --no-train --asset $(NERF_DIR)/$$o --views work/objects/$$o/views_test --reps 5 || exit 1; \
	  else echo "bench-nerf: no asset $(NERF_DIR)/$$o (make nerf OBJ=$$o NERF_DIR=$(NERF_DIR))"; fi; \
	done
# --- end nerf targets ---
# --- harness targets ---
# Evaluation on the digital twins. Runs go under $(RUNS) (git-ignored); tables into results/.
# Tracks of our protocol, per object (3 videos each); frames $(EVAL_FRAMES) of each.
PAPER_OBJECTS ?= 003_cracker_box 004_sugar_box 006_mustard_bottle 021_bleach_cleanser 035_power_drill
EVAL_FRAMES   ?= 1:600
# How paper-table and baselines treat finished runs: --reuse keeps those made with the same configuration;
# REUSE="--reuse --reuse-code" also tracks again those made by other code (another commit, uncommitted changes).
REUSE         ?= --reuse
RUNS          ?= work/runs
PIXTRACK       = $(RELEASE_BIN)
tracks_of      = $(strip $(if $(filter 003_cracker_box,$(1)),0050 0054 0059) $(if $(filter 004_sugar_box,$(1)),0049 0051 0054) \
                 $(if $(filter 006_mustard_bottle,$(1)),0050 0052 0046) $(if $(filter 021_bleach_cleanser,$(1)),0051 0054 0055) \
                 $(if $(filter 035_power_drill,$(1)),0050 0054 0056))
comma := ,
space := $(empty) $(empty)
ABL_OBJ       ?= 006_mustard_bottle
ABL_VIDEOS    ?= 0050 0052
ABL_FRAMES    ?= 1:100
ABLATIONS     ?= depth-jacobian-off no-occlusion no-cache rgb-features no-robust mesh-template static-keyframe no-motion-prior no-shading

.PHONY: paper-table paper-table-noreloc occluders overlays ablations ablations-real nightly bench-track

NIGHTLY_OBJECTS ?= 006_mustard_bottle
NIGHTLY_VIDEOS  ?= 0050
NIGHTLY_FRAMES  ?= 1:200

# The committed per-frame CSVs of the runs in $(1)/*/ -> $(2)/<run>.csv.gz, with the runs' common protocol, data and
# code records beside them (from `pixtrack merge`, which refuses runs of different protocols or data).
define frames_out
mkdir -p $(2) && rm -f $(2)/*.csv.gz $(2)/protocol.json $(2)/data.json $(2)/code.json && \
	for d in $(1)/*/; do gzip -9 -n -c $$d/frames.csv > $(2)/$$(basename $$d).csv.gz; done && \
	tmp=$$(mktemp -d) && $(PIXTRACK) merge $(1)/*/ --out $$tmp/m > /dev/null && \
	for f in protocol.json data.json code.json; do [ ! -f $$tmp/m/$$f ] || cp $$tmp/m/$$f $(2)/; done; rm -rf $$tmp
endef

# The paper tracks of every object in both modes: $(1) = folder of the runs, $(2) = --reloc (oracle | none).
define paper_runs
	@for o in $(PAPER_OBJECTS); do \
	  [ -f work/objects/$$o/manifest.json ] || $(MAKE) nerf OBJ=$$o || exit 1; \
	done
	@$(foreach o,$(PAPER_OBJECTS),for m in rgb rgbd; do \
	  out=$(1)/$(o)_$$m; \
	  $(PIXTRACK) eval --method pixtrack --template nerf --dataset $(TWIN_OUT) --objects $(o) \
	    --videos $(subst $(space),$(comma),$(call tracks_of,$(o))) --frames $(EVAL_FRAMES) --mode $$m --reloc $(2) \
	    --out $$out $(REUSE) || exit 1; \
	done;)
endef

paper-table: build-release twin ## views -> NeRFs -> twins -> both modes -> results/paper_table.{md,csv,tex} (keeps runs made with the same configuration: eval --reuse)
	$(call paper_runs,$(RUNS)/paper,oracle)
	$(PIXTRACK) table $(RUNS)/paper/*/frames.csv --out results --method pixtrack
	@$(call frames_out,$(RUNS)/paper,results/paper_frames)
	@echo "per-frame CSVs: results/paper_frames/*.csv.gz (pixtrack table reads them as they are)"
	@$(MAKE) --no-print-directory overlays

# The honest run: the same tracks with no relocalisation (a lost track stays lost; every later frame counts).
paper-table-noreloc: build-release twin ## the paper tracks without relocalisation (the honest run) -> results/noreloc/paper_table.{md,csv,tex}
	$(call paper_runs,$(RUNS)/paper_noreloc,none)
	$(PIXTRACK) table $(RUNS)/paper_noreloc/*/frames.csv --out results/noreloc --method pixtrack

# Other objects as occluders (`eval --occluders`), on the bleach of twin 0055 in RGB: the objects in front of it are
# tracked first (the master chef can, the sugar box, the mug with its mesh template — no NeRF asset of it — then
# the wood block with those three as its occluders), then the bleach with the can and the wood block, and without;
# under both protocols. Only tracker estimates reach the occlusion mask.
OCC_VIDEO  ?= 0055
OCC_FRAMES ?= 1:600
occ_eval    = $(PIXTRACK) eval --method pixtrack --dataset $(TWIN_OUT) --videos $(OCC_VIDEO) --frames $(OCC_FRAMES) --mode rgb $(REUSE)
occluders: build-release ## the bleach of twin 0055 in RGB with and without the other objects' tracks as occluders, both protocols -> results/occluders_{oracle,noreloc}.md
	@$(MAKE) --no-print-directory twin TWIN_VIDEOS="$(OCC_VIDEO)"
	@for o in 002_master_chef_can 004_sugar_box 021_bleach_cleanser 036_wood_block; do \
	  [ -f work/objects/$$o/manifest.json ] || $(MAKE) nerf OBJ=$$o || exit 1; \
	done
	@for r in oracle none; do d=$(RUNS)/occluders/$$r; \
	  $(occ_eval) --reloc $$r --template nerf --objects 002_master_chef_can --out $$d/002_master_chef_can || exit 1; \
	  $(occ_eval) --reloc $$r --template nerf --objects 004_sugar_box --out $$d/004_sugar_box || exit 1; \
	  $(occ_eval) --reloc $$r --template mesh --objects 025_mug --out $$d/025_mug || exit 1; \
	  $(occ_eval) --reloc $$r --template nerf --objects 036_wood_block --out $$d/036_wood_block \
	    --occluders $$d/002_master_chef_can,$$d/004_sugar_box,$$d/025_mug || exit 1; \
	  $(occ_eval) --reloc $$r --template nerf --objects 021_bleach_cleanser --out $$d/021_bleach_cleanser || exit 1; \
	  $(occ_eval) --reloc $$r --template nerf --objects 021_bleach_cleanser --out $$d/021_bleach_cleanser_occ \
	    --occluders $$d/002_master_chef_can,$$d/036_wood_block || exit 1; \
	done
	$(PIXTRACK) table $(RUNS)/occluders/oracle/*/frames.csv --compare results/occluders_oracle.md --note "$(OCC_NOTE)"
	$(PIXTRACK) table $(RUNS)/occluders/none/*/frames.csv --compare results/occluders_noreloc.md --note "$(OCC_NOTE)"
OCC_NOTE ?= Command: \`make occluders\` (twin $(OCC_VIDEO), frames $(OCC_FRAMES), RGB). Rows \`pixtrack+occluders\` are tracked with the estimates of the runs named in their method.json as occluders: the wood block with the master chef can, the sugar box and the mug (mesh template), the bleach with the can and the wood block; the other rows are those occluder runs and the bleach without occluders.

# Overlay pictures of the paper run: object:video:frame triplets; each drawn for both modes.
OVERLAYS ?= 003_cracker_box:0050:100 004_sugar_box:0049:100 006_mustard_bottle:0050:100 021_bleach_cleanser:0055:50 035_power_drill:0050:100
overlays: ## contour overlays (GT green, estimate magenta) of the paper run -> results/overlays/
	@for t in $(OVERLAYS); do IFS=: read o v f <<< "$$t"; for m in rgb rgbd; do \
	  [ -f $(RUNS)/paper/$${o}_$$m/frames.csv ] || continue; \
	  if [ ! -f $(TWIN_OUT)/data/$$v/$$(printf %06d $$f)-color.png ]; then echo "overlays: $$v frame $$f not rendered, skipped"; continue; fi; \
	  $(PIXTRACK) overlay --dataset $(TWIN_OUT) --video $$v --frame $$f --objects $$o \
	    --run-csv $(RUNS)/paper/$${o}_$$m/frames.csv --out results/overlays/$${o}_$${v}_$${f}_$$m.png || exit 1; \
	done; done

ablations: build-release ## each ablation vs the full method on $(ABL_OBJ), twin $(ABL_VIDEOS), frames $(ABL_FRAMES) -> results/ablations.md; and on the real clips -> results/ablations_real.md
	@[ -f work/objects/$(ABL_OBJ)/manifest.json ] || $(MAKE) nerf OBJ=$(ABL_OBJ)
	@$(MAKE) twin TWIN_VIDEOS="$(ABL_VIDEOS)"
	rm -rf $(RUNS)/ablations
	@for m in rgb rgbd; do for a in full $(ABLATIONS); do \
	  case "$$m:$$a" in rgb:depth-jacobian-off|rgb:no-occlusion|rgbd:no-shading) continue;; esac; \
	  abl=$$( [ $$a = full ] || echo --ablation $$a ); \
	  $(PIXTRACK) eval --method pixtrack --template nerf $$abl --dataset $(TWIN_OUT) --objects $(ABL_OBJ) \
	    --videos $(subst $(space),$(comma),$(ABL_VIDEOS)) --frames $(ABL_FRAMES) --mode $$m \
	    --out $(RUNS)/ablations/$${a}_$$m > /dev/null || exit 1; \
	done; done
	$(PIXTRACK) table $(RUNS)/ablations/*/frames.csv --compare results/ablations.md
	@$(MAKE) --no-print-directory ablations-real

ablations-real: build-release ## each ablation vs the full method on the real clips (the paper objects they hold, no relocalisation) -> results/ablations_real.md
	@objs="$(call real_present,$(REAL_OBJECTS))"; \
	for o in $$objs; do [ -f work/objects/$$o/manifest.json ] || $(MAKE) nerf OBJ=$$o || exit 1; done; \
	rm -rf $(RUNS)/ablations_real; \
	for m in rgb rgbd; do for a in full $(ABLATIONS); do \
	  case "$$m:$$a" in rgb:depth-jacobian-off|rgb:no-occlusion|rgbd:no-shading) continue;; esac; \
	  abl=$$( [ $$a = full ] || echo --ablation $$a ); \
	  $(PIXTRACK) eval --method pixtrack --template nerf $$abl --dataset $(REAL_ROOT) --objects $$(echo $$objs | tr ' ' ,) \
	    --videos $(subst $(space),$(comma),$(REAL_VIDEOS)) --frames $(REAL_FRAMES) --mode $$m --reloc none \
	    --out $(RUNS)/ablations_real/$${a}_$$m > /dev/null || exit 1; \
	done; done
	$(PIXTRACK) table $(RUNS)/ablations_real/*/frames.csv --compare results/ablations_real.md \
	  --note "Command: \`make ablations-real\` (real clips $(REAL_VIDEOS), frames $(REAL_FRAMES), each object's clips pooled; what each switch does on these clips is summarised in results/README.md)."

nightly: build-release ## fixed twin subset and the real clips, both modes, vs results/baseline.json -> results/nightly/DATE.md, history.csv; fails on regression
	@for o in $(NIGHTLY_OBJECTS) $(call real_present,$(REAL_OBJECTS)); do [ -f work/objects/$$o/manifest.json ] || $(MAKE) nerf OBJ=$$o || exit 1; done
	@$(MAKE) twin TWIN_VIDEOS="$(NIGHTLY_VIDEOS)"
	rm -rf $(RUNS)/nightly
	@for m in rgb rgbd; do \
	  $(PIXTRACK) eval --method pixtrack --template nerf --dataset $(TWIN_OUT) --objects $(subst $(space),$(comma),$(NIGHTLY_OBJECTS)) \
	    --videos $(subst $(space),$(comma),$(NIGHTLY_VIDEOS)) --frames $(NIGHTLY_FRAMES) --mode $$m --out $(RUNS)/nightly/$$m > /dev/null || exit 1; \
	  $(PIXTRACK) eval --method pixtrack --template nerf --dataset $(REAL_ROOT) \
	    --objects $(subst $(space),$(comma),$(call real_present,$(REAL_OBJECTS))) --videos $(subst $(space),$(comma),$(REAL_VIDEOS)) \
	    --frames $(REAL_FRAMES) --mode $$m --reloc none --out $(RUNS)/nightly/real_$$m > /dev/null || exit 1; \
	done
	$(PIXTRACK) nightly $(RUNS)/nightly/rgb/frames.csv $(RUNS)/nightly/rgbd/frames.csv \
	  $(RUNS)/nightly/real_rgb/frames.csv $(RUNS)/nightly/real_rgbd/frames.csv $(if $(UPDATE_BASELINE),--update-baseline,)

# Real clips: the NeRF-template tracker on BENCH_FRAMES of one twin video per paper object (BENCH_TRACKS,
# object:video), RGB and RGB-D, cache on and off, BENCH_REPEATS interleaved repetitions -> results/bench_track.md.
# Without the twin or an object's NeRF asset it says so and runs the synthetic-scene bench instead.
BENCH_TRACKS  ?= 003_cracker_box:0050 004_sugar_box:0049 006_mustard_bottle:0050 021_bleach_cleanser:0051 035_power_drill:0050
BENCH_FRAMES  ?= 1:100
BENCH_REPEATS ?= 1
BENCH_NOTE    ?= Command: \`make bench-track\` (\`pixtrack bench-track --frames $(BENCH_FRAMES) --repeats $(BENCH_REPEATS)\`), $(shell date -u +%Y-%m-%d), $(shell nproc) CPU cores, load average at start $(shell cut -d' ' -f1-3 /proc/loadavg 2>/dev/null). Twin clips at 640×480, frames $(BENCH_FRAMES), oracle relocalisation; fps = frames / total step time (frame decoding excluded). The machine is shared: timings move with its load.

bench-track: build-release ## tracking fps per object at 640x480 on twin clips, RGB and RGB-D, cache on and off, per-stage split -> results/bench_track.md
	@if [ -f $(TWIN_OUT)/image_sets/classes.txt ] && $(foreach t,$(BENCH_TRACKS),[ -f work/objects/$(firstword $(subst :, ,$(t)))/manifest.json ] && [ -d $(TWIN_OUT)/data/$(lastword $(subst :, ,$(t))) ] &&) true; then \
	  $(PIXTRACK) bench-track --dataset $(TWIN_OUT) --tracks $(subst $(space),$(comma),$(BENCH_TRACKS)) --frames $(BENCH_FRAMES) \
	    --repeats $(BENCH_REPEATS) --report results/bench_track.md --note "$(BENCH_NOTE)"; \
	else \
	  echo "bench-track: SKIP the real clips ($(TWIN_OUT) or a NeRF asset in work/objects/ is missing: make twin, make nerf OBJ=...); running the synthetic-scene bench instead"; \
	  $(CARGO) test --release -p tracker --lib bench_track_640x480 -- --ignored --nocapture; \
	fi
# --- end harness targets ---
# --- real targets ---
# The real YCB-Video clips, the benchmark of record: every method x mode x clip-object of REAL_VIDEOS (frames
# REAL_FRAMES), under both protocols -- the clip as one window from the first frame's GT with no relocalisation,
# and the oracle protocol. Runs under $(RUNS)/real/<reloc>/<method>_<mode> (kept when made with the same
# configuration: REUSE); merged per protocol into results/real/<reloc>/ (per-frame CSV gzipped, protocol, data and
# code records), tabulated into results/real.{md,csv}, with contour overlays of frames REAL_OVERLAY_FRAMES.
# REAL_OBJECTS: the objects to track where the clips hold them (default: the paper's five; `make real-all` takes
# every object of the clips and builds the NeRF assets it lacks).
REAL_ROOT     ?= $(YCB_ROOT)
REAL_VIDEOS   ?= 0001 0002 0049
REAL_FRAMES   ?= 1:20
REAL_OBJECTS  ?= $(PAPER_OBJECTS)
REAL_METHODS  ?= pixtrack pixtrack+mesh-template keyframes icp pnp hold
REAL_RELOCS   ?= none oracle
REAL_OUT      ?= results/real
REAL_OVERLAY_FRAMES ?= 1 10 20
# the objects of REAL_OBJECTS that the clips hold (poses/index.json)
real_present   = $(shell python3 -c 'import json,sys; d=json.load(open(sys.argv[1]))["objects_per_video"]; \
  want=sys.argv[2].split(); have={o for v in sys.argv[3].split() for o in d.get(v, [])}; \
  print(" ".join(o for o in want if o in have))' "$(REAL_ROOT)/poses/index.json" "$(1)" "$(REAL_VIDEOS)")
real_clip_objects = $(shell python3 -c 'import json,sys; d=json.load(open(sys.argv[1]))["objects_per_video"]; \
  print(" ".join(sorted({o for v in sys.argv[2].split() for o in d.get(v, [])})))' \
  "$(REAL_ROOT)/poses/index.json" "$(REAL_VIDEOS)")
REAL_NOTE ?= Command: \`make real\` (videos $(REAL_VIDEOS), frames $(REAL_FRAMES) of each, every method in both modes where it applies: icp needs depth, pnp is RGB). pixtrack = the NeRF template; pixtrack+mesh-template = the textured YCB mesh as the template; keyframes = the nearest static training view as the reference; icp = Open3D point-to-plane ICP on the depth; pnp = SIFT + PnP-RANSAC against the training views; hold = the previous estimate (the floor). The GT is the dataset's own (meta.mat). Tabulated $(shell date -u +%Y-%m-%d) on $(shell nproc) CPU cores (load average $(shell cut -d' ' -f1-3 /proc/loadavg 2>/dev/null) then); the fps columns are the tracking runs' own on a shared machine, not the speed benchmark (make bench-track).

.PHONY: real real-all real-runs real-overlays

real: build-release setup-venv ## every method x mode x clip-object of the real clips, both protocols -> results/real.{md,csv}, results/real/
	@[ -d "$(REAL_ROOT)/data/$(firstword $(REAL_VIDEOS))" ] || { echo "real: no real clips in $(REAL_ROOT)/data (set YCB_ROOT)"; exit 1; }
	@$(MAKE) --no-print-directory real-runs REAL_PRESENT="$(call real_present,$(REAL_OBJECTS))"
	@$(MAKE) --no-print-directory real-overlays REAL_PRESENT="$(call real_present,$(REAL_OBJECTS))"
	@if [ -f $(GT_AUDIT_OUT)/$(firstword $(REAL_VIDEOS))/refine.json ]; then $(MAKE) --no-print-directory real-refined; \
	  else echo "real: no refined GT in $(GT_AUDIT_OUT) (make gt-audit): scored against the dataset's GT only"; fi

# The runs of make real scored against the GT audit's refined GT as well ($(GT_AUDIT_OUT), make gt-audit):
# $(REAL_OUT)_refined.md in the layout of $(REAL_OUT).md, and a section of both side by side at the end of
# $(REAL_OUT).md. The dataset's GT stays the standard.
.PHONY: real-refined
real-refined: ## the runs of make real against the GT audit's refined GT too -> results/real_refined.md, a section in results/real.md
	@for r in $(REAL_RELOCS); do mkdir -p $(REAL_OUT)_refined/$$r && \
	  for f in code.json data.json protocol.json; do cp $(REAL_OUT)/$$r/$$f $(REAL_OUT)_refined/$$r/ || exit 1; done && \
	  $(PIXTRACK) rescore $(REAL_OUT)/$$r/frames.csv.gz --out $(REAL_OUT)_refined/$$r/frames.csv.gz \
	    --gt-refined $(GT_AUDIT_OUT) $(if $(YCB_ROOT),--ycb-root $(YCB_ROOT),) || exit 1; done
	$(PIXTRACK) table $(REAL_OUT)_refined/*/frames.csv.gz --clips $(REAL_OUT)_refined.md \
	  --title "Real YCB-Video clips against the GT audit's refined GT" \
	  --note "Command: \`make real-refined\`: the per-frame rows of $(REAL_OUT).md re-scored (\`pixtrack rescore --gt-refined $(GT_AUDIT_OUT)\`) against the GT that \`make gt-audit\` refined (results/gt_audit.md). The dataset's GT (meta.mat) is the standard: $(REAL_OUT).md. Under oracle relocalisation the restarts stay where the dataset's GT put them (a re-scoring, not a re-run)." > /dev/null
	$(PY) -m render_scripts.realism gt-compare --standard $(REAL_OUT)/none/frames.csv.gz \
	  --refined $(REAL_OUT)_refined/none/frames.csv.gz --into $(REAL_OUT).md \
	  --note "The runs above without relocalisation, each median against the dataset's GT (the standard, as everywhere above) → against the GT refined by \`make gt-audit\` (results/gt_audit.md; the full tables in $(REAL_OUT)_refined.md). Command: \`make real-refined\`. A failed frame counts as infinite."

real-all: ## make real with every object of the clips (builds the NeRF assets it lacks)
	@$(MAKE) --no-print-directory real REAL_OBJECTS="$(real_clip_objects)" REAL_OUT=results/real_all

real-runs:
	@for o in $(REAL_PRESENT); do [ -f work/objects/$$o/manifest.json ] || $(MAKE) nerf OBJ=$$o || exit 1; done
	@for r in $(REAL_RELOCS); do for m in $(REAL_METHODS); do for mode in rgb rgbd; do \
	  case "$$m:$$mode" in (icp:rgb|pnp:rgbd) continue;; esac; \
	  case "$$m" in (pixtrack+mesh-template) meth="--method pixtrack --ablation mesh-template";; (*) meth="--method $$m";; esac; \
	  echo "real: $$r $$m $$mode"; \
	  $(PIXTRACK) eval $$meth --dataset $(REAL_ROOT) --objects $(subst $(space),$(comma),$(REAL_PRESENT)) \
	    --videos $(subst $(space),$(comma),$(REAL_VIDEOS)) --frames $(REAL_FRAMES) --mode $$mode --reloc $$r \
	    --python $(PY) --out $(RUNS)/real/$$r/$${m}_$$mode $(REUSE) > /dev/null || exit 1; \
	done; done; done
	@for r in $(REAL_RELOCS); do rm -rf $(REAL_OUT)/$$r && \
	  $(PIXTRACK) merge $(RUNS)/real/$$r/*/ --out $(REAL_OUT)/$$r > /dev/null && \
	  gzip -9 -n -f $(REAL_OUT)/$$r/frames.csv && rm -f $(REAL_OUT)/$$r/*_ycbv-test.csv || exit 1; \
	done
	$(PIXTRACK) table $(REAL_OUT)/*/frames.csv.gz --clips $(REAL_OUT).md --title "Real YCB-Video clips" --note "$(REAL_NOTE)" > /dev/null
	@echo "real: $(REAL_OUT).md, $(REAL_OUT).csv, per-frame rows in $(REAL_OUT)/*/frames.csv.gz"

real-overlays:
	@for v in $(REAL_VIDEOS); do for f in $(REAL_OVERLAY_FRAMES); do for mode in rgb rgbd; do \
	  objs=$$(python3 -c 'import json,sys; d=json.load(open(sys.argv[1]))["objects_per_video"]; \
	    print(",".join(o for o in sys.argv[2].split() if o in d.get(sys.argv[3], [])))' "$(REAL_ROOT)/poses/index.json" "$(REAL_PRESENT)" $$v); \
	  [ -n "$$objs" ] || continue; \
	  $(PIXTRACK) overlay --dataset $(REAL_ROOT) --video $$v --frame $$f --objects $$objs --method pixtrack --mode $$mode \
	    --run-csv $(REAL_OUT)/none/frames.csv.gz --out $(REAL_OUT)/overlays/$${v}_$$(printf %06d $$f)_$$mode.jpg > /dev/null || exit 1; \
	done; done; done
	@for m in rgb rgbd; do $(PIXTRACK) overlay --dataset $(REAL_ROOT) --run-csv $(REAL_OUT)/none/frames.csv.gz --method pixtrack --mode $$m --tracks $(REAL_OUT)/tracks --formats gif > /dev/null || exit 1; done
	@echo "real: overlays in $(REAL_OUT)/overlays/ (green = GT, magenta = pixtrack's estimate, no relocalisation)"

# The realism ladder: twins of the real clips' frames (REALISM_VIDEOS, REALISM_FRAMES), each rung the one before
# plus one effect of the real frames (render_scripts/realism.py), the same methods run on every rung and on the real
# frames, and each rung's medians beside the real ones -> results/realism.md. Needs the GT audit's refined GT
# ($(GT_AUDIT_OUT), make gt-audit): the audit's poses place the objects of rungs gt_error and lighting, its
# registration the colour of rung registration; the image effects are fitted and added on the lighting rung. The first frame of each clip is the start, so the medians are over the others.
REALISM_VIDEOS  ?= 0001 0002 0049
REALISM_FRAMES  ?= 1:10
REALISM_OUT     ?= work/realism
REALISM_METHODS ?= pixtrack:rgb pixtrack:rgbd icp:rgbd
REALISM_RUNGS   ?= ideal gt_error lighting registration colour camera surroundings
REALISM_EFFECTS  = $(if $(filter registration,$(1)),--registration $(GT_AUDIT_OUT)) \
  $(if $(filter colour,$(1)),--colour) $(if $(filter camera,$(1)),--blur --noise) \
  $(if $(filter surroundings,$(1)),--surroundings)
REALISM_DESC = ideal=the twin as make twin renders it (the dataset's GT is the truth);gt_error=rendered at the GT audit's refined GT, started from and scored against the dataset's GT (the GT's error);lighting=path-traced by mitsuba under the twin's lights (shadows, interreflection) instead of pyrender's rasterised shading;registration=the colour image seen by the audit's colour camera (offset, scale, roll against the depth / GT camera);colour=the camera's colour response and the scan's colours (per-channel LUT fitted to the real objects' pixels);camera=blur and pixel noise fitted to the real frames (texture and optics blur, camera noise);surroundings=the real frames' background and clutter, colour and depth
# the twin the image effects start from: the path-traced one where the ladder has it
REALISM_BASE  = $(REALISM_OUT)/$(if $(filter lighting,$(REALISM_RUNGS)),lighting,gt_error)
REALISM_FIRST = $(firstword $(subst :, ,$(REALISM_FRAMES)))
REALISM_LAST  = $(lastword $(subst :, ,$(REALISM_FRAMES)))

.PHONY: realism realism-twins realism-runs realism-side realism-report
realism: build-release setup-venv ## the realism ladder on the real clips' frames -> results/realism.md (needs make gt-audit)
	@$(MAKE) --no-print-directory realism-twins
	@$(MAKE) --no-print-directory realism-runs REAL_PRESENT="$(call real_present,$(REAL_OBJECTS))"
	@$(MAKE) --no-print-directory realism-side REAL_PRESENT="$(call real_present,$(REAL_OBJECTS))"
	@$(MAKE) --no-print-directory realism-report

# Two variants off the ladder, each changing one thing: the registration rung with the registration as one image
# shift (no scale, no roll), and the real frames tracked with the audit's colour camera (K_colour) as the camera.
REALISM_SIDE_METHODS ?= pixtrack:rgb pixtrack:rgbd
REALISM_SIDE = registration_shift=$(subst $(space),$(comma),$(REALISM_SIDE_METHODS))=registration: the colour registration as the one image shift it makes where the objects are, without its scale and roll
REALISM_SIDE_REAL = real_colour_camera=pixtrack:rgb=real: the real frames with the audit's colour camera (K_colour: focal lengths and principal point) as their camera in meta.mat (RGB only: the depth stays in the depth camera)
realism-side:
	$(PY) -m render_scripts.realism effects --twin $(REALISM_BASE) --out $(REALISM_OUT)/registration_shift \
	  --videos $(subst $(space),$(comma),$(REALISM_VIDEOS)) --frames $(REALISM_FRAMES) --registration $(GT_AUDIT_OUT) \
	  --registration-shift-only $(RS_ROOT_ARG) --quiet
	$(PY) -m render_scripts.realism colour-camera --refined $(GT_AUDIT_OUT) --videos $(subst $(space),$(comma),$(REALISM_VIDEOS)) \
	  --frames $(REALISM_FRAMES) --out $(REALISM_OUT)/real_colour_camera $(RS_ROOT_ARG)
	@for r in registration_shift real_colour_camera; do \
	  ms="$(REALISM_SIDE_METHODS)"; [ $$r = registration_shift ] || ms=pixtrack:rgb; for mm in $$ms; do \
	  m=$${mm%%:*}; mode=$${mm##*:}; echo "realism: $$r $$m $$mode"; \
	  $(PIXTRACK) eval --method $$m --dataset $(REALISM_OUT)/$$r --objects $(subst $(space),$(comma),$(REAL_PRESENT)) \
	    --videos $(subst $(space),$(comma),$(REALISM_VIDEOS)) --frames $(REALISM_FRAMES) --mode $$mode --reloc none \
	    --python $(PY) --out $(RUNS)/realism/$$r/$${m}_$$mode $(REUSE) > /dev/null || exit 1; \
	done; done

realism-report: ## the realism ladder's table from the runs of make realism -> results/realism.md
	$(PY) -m render_scripts.realism report --runs $(RUNS)/realism --out results/realism.md \
	  --videos $(subst $(space),$(comma),$(REALISM_VIDEOS)) --frames $$(($(REALISM_FIRST) + 1)):$(REALISM_LAST) \
	  --methods $(subst $(space),$(comma),$(REALISM_METHODS)) --rungs "$(REALISM_DESC)" \
	  $(foreach r,$(filter-out ideal gt_error lighting,$(REALISM_RUNGS)),--fitted $(r)=$(REALISM_OUT)/$(r)) $(RS_ROOT_ARG) \
	  $(if $(wildcard $(RUNS)/realism/registration_shift),--side "$(REALISM_SIDE)") \
	  $(if $(wildcard $(RUNS)/realism/real_colour_camera),--side "$(REALISM_SIDE_REAL)") \
	  --note "# Realism ladder: twins of the real clips' frames against the real frames\n\nCommand: \`make realism\` (videos $(REALISM_VIDEOS), frames $(REALISM_FRAMES), medians over frames $$(($(REALISM_FIRST) + 1))–$(REALISM_LAST): the first is the start; objects $(call real_present,$(REAL_OBJECTS)); no relocalisation). Each rung is the one above plus one effect of the real frames, fitted per video on the real frames of $(REALISM_FRAMES); the same binary tracks every rung and the real frames in one run. A failed frame (more than 10 cm or 10 deg off, or one the tracker could not refine) counts as infinite in a median; a ratio is real / twin, so above 1 the twin is optimistic."

realism-twins:
	@for v in $(REALISM_VIDEOS); do ls $(GT_AUDIT_OUT)/$$v/refine.json > /dev/null || { echo "realism: no refined GT of $$v in $(GT_AUDIT_OUT) (make gt-audit)"; exit 1; }; done
	@for v in $(REALISM_VIDEOS); do $(PY) -m render_scripts.twin --video $$v --frames $(REALISM_FRAMES) \
	  --out $(REALISM_OUT)/ideal $(RS_ROOT_ARG) --quiet || exit 1; done
	$(PY) -m render_scripts.realism gt-twin --refined $(GT_AUDIT_OUT) --videos $(subst $(space),$(comma),$(REALISM_VIDEOS)) \
	  --frames $(REALISM_FRAMES) --out $(REALISM_OUT)/gt_error $(RS_ROOT_ARG) --quiet
	$(if $(filter lighting,$(REALISM_RUNGS)),$(PY) -m render_scripts.realism gt-twin --refined $(GT_AUDIT_OUT) \
	  --videos $(subst $(space),$(comma),$(REALISM_VIDEOS)) --frames $(REALISM_FRAMES) --out $(REALISM_OUT)/lighting \
	  --renderer mitsuba $(RS_ROOT_ARG) --quiet)
	@rungs="$(filter-out ideal gt_error lighting,$(REALISM_RUNGS))"; have=""; for r in $$rungs; do have="$$have $$r"; \
	  echo "realism: rung $$r"; \
	  $(MAKE) --no-print-directory -s realism-effects RUNG=$$r HAVE="$$have" || exit 1; done

realism-effects:
	$(PY) -m render_scripts.realism effects --twin $(REALISM_BASE) --out $(REALISM_OUT)/$(RUNG) \
	  --videos $(subst $(space),$(comma),$(REALISM_VIDEOS)) --frames $(REALISM_FRAMES) \
	  $(call REALISM_EFFECTS,$(HAVE)) $(RS_ROOT_ARG) --quiet

realism-runs:
	@for o in $(REAL_PRESENT); do [ -f work/objects/$$o/manifest.json ] || $(MAKE) nerf OBJ=$$o || exit 1; done
	@for r in real $(REALISM_RUNGS); do for mm in $(REALISM_METHODS); do \
	  m=$${mm%%:*}; mode=$${mm##*:}; \
	  case "$$r" in (real) ds=$(REAL_ROOT);; (*) ds=$(REALISM_OUT)/$$r;; esac; \
	  echo "realism: $$r $$m $$mode"; \
	  $(PIXTRACK) eval --method $$m --dataset $$ds --objects $(subst $(space),$(comma),$(REAL_PRESENT)) \
	    --videos $(subst $(space),$(comma),$(REALISM_VIDEOS)) --frames $(REALISM_FRAMES) --mode $$mode --reloc none \
	    --python $(PY) --out $(RUNS)/realism/$$r/$${m}_$$mode $(REUSE) > /dev/null || exit 1; \
	done; done
# --- end real targets ---
# --- baselines targets ---
# Every method on the same twin frames, interleaved per object so that their fps are measured under the same load
# pixtrack (NeRF template), keyframes (static training view as the reference), icp (RGB-D, Open3D),
# pnp (RGB, OpenCV SIFT over the training views) and hold (the floor). Runs under $(RUNS)/baselines/ skip what is
# complete and resume what is partial; `rm -rf $(RUNS)/baselines` for a fresh timing. BASE_* select a subset.
BASE_OBJECTS ?= $(PAPER_OBJECTS)
BASE_FRAMES  ?= 1:100
BASE_METHODS ?= pixtrack keyframes icp pnp hold
BASE_NOTE    ?= Twins of the paper's 15 tracks (3 videos per object), frames $(BASE_FRAMES) of each, both modes, tabulated by make baselines on $(shell nproc) CPU cores ($(shell date -u +%Y-%m-%d)); the code line below names the builds that tracked the runs.

.PHONY: baselines

baselines: build-release setup-venv ## pixtrack, keyframes, icp, pnp, hold on the same twin frames ($(BASE_FRAMES)) -> results/baselines.md
	@for o in $(BASE_OBJECTS); do [ -f work/objects/$$o/manifest.json ] || $(MAKE) nerf OBJ=$$o || exit 1; done
	@$(MAKE) twin
	@$(foreach o,$(BASE_OBJECTS),for m in $(BASE_METHODS); do for mode in rgb rgbd; do \
	  case "$$m:$$mode" in (icp:rgb|pnp:rgbd) continue;; esac; \
	  out=$(RUNS)/baselines/$(o)_$${m}_$$mode; \
	  echo "baselines: $(o) $$m $$mode"; \
	  nice $(PIXTRACK) eval --method $$m --dataset $(TWIN_OUT) --objects $(o) \
	    --videos $(subst $(space),$(comma),$(call tracks_of,$(o))) --frames $(BASE_FRAMES) --mode $$mode \
	    --python $(PY) --out $$out $(REUSE) > /dev/null || exit 1; \
	done; done;)
	@$(call frames_out,$(RUNS)/baselines,results/baselines_frames)
	$(PIXTRACK) table results/baselines_frames/*.csv.gz --method pixtrack --baselines results/baselines.md --note "$(BASE_NOTE)"
# --- end baselines targets ---
# --- basin targets ---
# Basin of convergence of single-frame refinement: real frames of ../shared/ycb/real/0050 (NeRF and mesh
# templates, 1 cm / 3°, 2 cm / 5°, 5 cm / 10°) and five rendered twin frames per paper object -> results/basin.md.
# A measurement, not a test (about 4 min on 2 cores with 30 trials per real case, once its inputs exist). BASIN_ARGS
# go to `pixtrack basin` (e.g. --trials 100 --templates nerf). Its inputs are made first where missing
# (`basin-inputs`): the paper objects' NeRF assets (`make nerf`, about 3 min each) and the twin check's frames only
# (BASIN_TWIN_FRAMES of BASIN_TWIN_VIDEOS, not whole videos).
BASIN_ARGS ?= --trials 30

# The twin check's frames (pixtrack basin's --twin-tracks / --twin-frames defaults) and where its variants go.
BASIN_TWIN_VIDEOS ?= 0049 0050 0051
BASIN_TWIN_FRAMES ?= 100,200,300,400,500
BASIN_VARIANTS    ?= work/twin_variants

.PHONY: basin basin-inputs basin-variants

basin-inputs: build-release setup-venv ## what the basin targets read, made where missing: the paper objects' NeRF assets, the twin check's frames
	@[ -n "$(YCB_ROOT)" ] || { echo "basin-inputs: no YCB data (set YCB_ROOT)"; exit 1; }
	@for o in $(PAPER_OBJECTS); do [ -f work/objects/$$o/manifest.json ] || $(MAKE) nerf OBJ=$$o || exit 1; done
	@for v in $(BASIN_TWIN_VIDEOS); do \
	  $(PY) -m render_scripts.twin --video $$v --frames $(BASIN_TWIN_FRAMES) --out $(TWIN_OUT) $(RS_ROOT_ARG) --quiet || exit 1; \
	done

basin: basin-inputs ## basin of convergence on the real 0050 frames and the twins -> results/basin.md
	$(PIXTRACK) basin --ycb-root $(YCB_ROOT) --twin $(TWIN_OUT) $(BASIN_ARGS)

basin-variants: basin-inputs ## the twin check again on the same frames without shading, then without sensor noise too -> results/basin_variants.md
	@for v in $(BASIN_TWIN_VIDEOS); do \
	  $(PY) -m render_scripts.twin --video $$v --frames $(BASIN_TWIN_FRAMES) --out $(BASIN_VARIANTS)/ambient \
	    --lighting ambient $(RS_ROOT_ARG) --quiet && \
	  $(PY) -m render_scripts.twin --video $$v --frames $(BASIN_TWIN_FRAMES) --out $(BASIN_VARIANTS)/ambient_clean \
	    --lighting ambient --no-noise $(RS_ROOT_ARG) --quiet || exit 1; \
	done
	$(PIXTRACK) basin --ycb-root $(YCB_ROOT) --trials 0 --twin $(TWIN_OUT) --twin-frames $(BASIN_TWIN_FRAMES) \
	  --twin-variants ambient=$(BASIN_VARIANTS)/ambient,ambient_clean=$(BASIN_VARIANTS)/ambient_clean \
	  --out results/basin_variants.md --trials-csv $(RUNS)/basin_variants/trials.csv

.PHONY: basin-sensor
basin-sensor: basin-inputs ## the twin check again with the twins' depth noise taken apart: no incidence term, then no noise at all (dropouts kept) -> results/basin_sensor.md
	@for v in $(BASIN_TWIN_VIDEOS); do \
	  $(PY) -m render_scripts.twin --video $$v --frames $(BASIN_TWIN_FRAMES) --out $(BASIN_VARIANTS)/noangle \
	    --sensor '{"sigma_angle_m": 0}' $(RS_ROOT_ARG) --quiet && \
	  $(PY) -m render_scripts.twin --video $$v --frames $(BASIN_TWIN_FRAMES) --out $(BASIN_VARIANTS)/nonoise_drops \
	    --sensor '{"sigma0_m": 0, "sigma_quad_m": 0, "sigma_angle_m": 0}' $(RS_ROOT_ARG) --quiet || exit 1; \
	done
	$(PIXTRACK) basin --ycb-root $(YCB_ROOT) --trials 0 --twin $(TWIN_OUT) --twin-frames $(BASIN_TWIN_FRAMES) \
	  --twin-variants noangle=$(BASIN_VARIANTS)/noangle,nonoise_drops=$(BASIN_VARIANTS)/nonoise_drops \
	  --out results/basin_sensor.md --trials-csv $(RUNS)/basin_sensor/trials.csv
# --- end basin targets ---
# --- gpu targets ---
# The GPU path (crate gpu/, wgpu compute shaders): each stage against the CPU's in the same run, on the adapter
# `--device gpu` takes (Mesa's software Vulkan driver, lavapipe, where there is no GPU) and on a hardware GPU where
# there is one. GPU_BENCH_ARGS go to the bench (e.g. --reps 30 --frames 100).
GPU_BENCH_ARGS ?=
.PHONY: bench-gpu
bench-gpu: ## the GPU path stage by stage (reference render, features, tracked frames) against the CPU -> results/gpu.md
	$(CARGO) run --release -p gpu --example bench_gpu -- --out results/gpu.md $(GPU_BENCH_ARGS)
# --- end gpu targets ---

.PHONY: config-doc
config-doc: build-release ## docs/configuration.md: every field of the method's configuration, its default and its doc comment
	python3 tools/config_doc.py --pixtrack $(RELEASE_BIN)
# --- features targets ---
# Learned dense features (features/, Python + torch on the CPU): a small U-Net trained on renders of the YCB objects
# outside the paper's five, exported to ONNX and run by the tracker through ONNX Runtime (`--features learned`).
# `make features` installs features/requirements.txt (torch, ~2.9 GB with its CUDA wheels) into .venv, renders the
# bank and trains (seeded: the same weights every time; a killed run resumes from work/features/), writing
# features/model/{pixfeat.onnx,fixture.json,fixture.f32,training.json}. FEATURES_ARGS go to pixfeat.train.
FEATURES_ARGS ?=
FEATURES_RUNS ?= $(RUNS)/features
FEATURES_VIDEOS ?= 0001 0002 0049
FEATURES_FRAMES ?= 1:20
FEATURES_OBJECTS ?= 003_cracker_box 004_sugar_box 006_mustard_bottle
FEATURES_KINDS ?= gradient learned rgb
FEATURES_RELOCS ?= none oracle
# the real single frames of 0050 (results/basin.md), the objects with a NeRF asset here
FEATURES_BASIN_ARGS ?= --trials 10 --objects 003_cracker_box,006_mustard_bottle
FEATURES_TWIN ?= work/twin
# The paper-table twins: one track per object with a NeRF asset (object:video), its first FEATURES_PAPER_FRAMES,
# oracle relocalisation as in results/paper_table.md (the full table is 15 tracks x 600 frames).
FEATURES_PAPER_TRACKS ?= 003_cracker_box:0050 004_sugar_box:0049 006_mustard_bottle:0050
FEATURES_PAPER_FRAMES ?= 1:300
# The speed benchmark: the paper twins' tracks, 640x480, their first FEATURES_BENCH_FRAMES
FEATURES_BENCH_TRACKS ?= $(subst $(space),$(comma),$(FEATURES_PAPER_TRACKS))
FEATURES_BENCH_FRAMES ?= 1:50
features_note = Command: \`make features-eval\` (real clips $(FEATURES_VIDEOS), frames $(FEATURES_FRAMES), objects $(FEATURES_OBJECTS); \
  paper-table twins $(FEATURES_PAPER_TRACKS), frames $(FEATURES_PAPER_FRAMES); basin $(FEATURES_BASIN_ARGS); speed frames $(FEATURES_BENCH_FRAMES))
features_note_end = Runs under \`$(FEATURES_RUNS)\`. What the numbers say and why: [features_notes.md](features_notes.md).
features_eval_run = $(PIXTRACK) eval --method pixtrack --features $(1) --mode $(2) --reloc $(3) $(REUSE)

.PHONY: features features-eval

$(VENV)/.features-installed: features/requirements.txt | $(VENV)/.installed
	$(PY) -m pip install -q --disable-pip-version-check -r features/requirements.txt
	@touch $@

features: $(VENV)/.features-installed ## train the learned features on renders (torch, CPU, seeded) -> features/model/pixfeat.onnx + training.json
	@[ -n "$(YCB_ROOT)" ] || { echo "features: no YCB data (set YCB_ROOT)"; exit 1; }
	cd features && PYTHONPATH=. nice ../$(PY) -m pixfeat.train --ycb-root $(YCB_ROOT) --work ../work/features --out model $(FEATURES_ARGS)

# Real clips under both protocols of results/real.md, the twins of the same frames (no relocalisation), the
# paper-table twins (oracle), the real single frames' basin and the per-stage speed, for every kind of features.
features-eval: build-release setup-venv ## gradient vs learned vs raw-RGB features on the real clips, their twins, the paper-table twins, the real basin and speed -> results/features.md
	@[ -d "$(YCB_ROOT)/data/$(firstword $(FEATURES_VIDEOS))" ] || { echo "features-eval: no real clips in $(YCB_ROOT)/data (set YCB_ROOT)"; exit 1; }
	@for o in $(FEATURES_OBJECTS); do [ -f work/objects/$$o/manifest.json ] || $(MAKE) nerf OBJ=$$o || exit 1; done
	@for v in $(FEATURES_VIDEOS); do \
	  $(PY) -m render_scripts.twin --video $$v --frames $(FEATURES_FRAMES) --out $(FEATURES_TWIN) $(RS_ROOT_ARG) --quiet || exit 1; \
	done
	@for t in $(FEATURES_PAPER_TRACKS); do \
	  $(PY) -m render_scripts.twin --video $${t#*:} --frames $(FEATURES_PAPER_FRAMES) --out $(FEATURES_TWIN) $(RS_ROOT_ARG) --quiet || exit 1; \
	done
	@objs=$(subst $(space),$(comma),$(FEATURES_OBJECTS)); vids=$(subst $(space),$(comma),$(FEATURES_VIDEOS)); \
	for f in $(FEATURES_KINDS); do for m in rgb rgbd; do \
	  for r in $(FEATURES_RELOCS); do \
	    echo "features-eval: real, reloc $$r, $$f $$m"; \
	    $(call features_eval_run,$$f,$$m,$$r) --dataset $(YCB_ROOT) --objects $$objs --videos $$vids --frames $(FEATURES_FRAMES) \
	      --out $(FEATURES_RUNS)/real_$$r/$${f}_$$m > /dev/null || exit 1; \
	  done; \
	  echo "features-eval: twin of the real clips, $$f $$m"; \
	  $(call features_eval_run,$$f,$$m,none) --dataset $(FEATURES_TWIN) --objects $$objs --videos $$vids --frames $(FEATURES_FRAMES) \
	    --out $(FEATURES_RUNS)/twin_none/$${f}_$$m > /dev/null || exit 1; \
	  for t in $(FEATURES_PAPER_TRACKS); do \
	    echo "features-eval: paper twin $$t, $$f $$m"; \
	    $(call features_eval_run,$$f,$$m,oracle) --dataset $(FEATURES_TWIN) --objects $${t%%:*} --videos $${t#*:} \
	      --frames $(FEATURES_PAPER_FRAMES) --out $(FEATURES_RUNS)/paper/$${f}_$${m}_$${t%%:*} > /dev/null || exit 1; \
	  done; \
	done; done
	@for d in $(addprefix real_,$(FEATURES_RELOCS)) twin_none; do \
	  $(PIXTRACK) table $(FEATURES_RUNS)/$$d/*/frames.csv --clips $(FEATURES_RUNS)/$${d}_clips.md --title "Features, $$d" > /dev/null || exit 1; \
	done
	@for f in $(FEATURES_KINDS); do \
	  echo "features-eval: basin $$f"; \
	  $(PIXTRACK) basin --ycb-root $(YCB_ROOT) --templates nerf --features $$f $(FEATURES_BASIN_ARGS) --twin-trials 0 \
	    --out $(FEATURES_RUNS)/basin_$$f.md --trials-csv $(FEATURES_RUNS)/basin_$$f.csv > /dev/null || exit 1; \
	  echo "features-eval: speed $$f"; \
	  $(PIXTRACK) bench-track --dataset $(FEATURES_TWIN) --tracks $(FEATURES_BENCH_TRACKS) \
	    --frames $(FEATURES_BENCH_FRAMES) --features $$f --report $(FEATURES_RUNS)/bench_$$f.md \
	    --note "Command: make features-eval (pixtrack bench-track --frames $(FEATURES_BENCH_FRAMES) --features $$f), $$(date -u +%F), load average at start $$(cut -d' ' -f1-3 /proc/loadavg)." > /dev/null || exit 1; \
	done
	$(PY) features/report.py --runs $(FEATURES_RUNS) --kinds "$(FEATURES_KINDS)" --relocs "$(FEATURES_RELOCS)" \
	  --ycb-root $(YCB_ROOT) --out results/features.md --note "$(features_note), tabulated $$(date -u +%F) on $$(nproc) cores. $(features_note_end)"
# --- end features targets ---
