# Lightcuts for Blender. `make render` and `make test` do all set-up on a fresh machine;
# every step is skipped when its outputs are newer than its inputs.

PYTHON_SYS ?= python3.11
VENV       := .venv
PY         := $(VENV)/bin/python
PIP        := $(VENV)/bin/pip
WHEELS     := build/wheels
VERSION    := $(shell sed -n 's/^version = "\(.*\)"/\1/p' blender_manifest.toml)
ZIP        := dist/lightcuts-$(VERSION).zip
CORE_SRC   := $(wildcard core/src/*.rs) core/Cargo.toml core/Cargo.lock core/pyproject.toml
ADDON_SRC  := $(shell find lightcuts_addon -name '*.py') blender_manifest.toml tools/build_extension.py
SCENES     := cornell_box spot_and_sun many_lights
BLENDS     := $(SCENES:%=sample_blends/%.blend)
SCENE      ?= sample_blends/cornell_box.blend

.PHONY: all venv core extension scenes render compare compare-all test test-rust test-python bench clean

all: extension

venv: $(VENV)/.stamp
$(VENV)/.stamp: requirements.txt
	$(PYTHON_SYS) -m venv $(VENV)
	$(PIP) install --quiet --upgrade pip
	$(PIP) install --quiet -r requirements.txt
	touch $@

# The native core as one abi3 wheel (cp311 and up).
core: $(WHEELS)/.core.stamp
$(WHEELS)/.core.stamp: $(VENV)/.stamp $(CORE_SRC)
	mkdir -p $(WHEELS)
	rm -f $(WHEELS)/lightcuts_core-*.whl
	$(VENV)/bin/maturin build --quiet --release -m core/Cargo.toml -o $(WHEELS)
	touch $@

# Pinned third-party wheels bundled in the extension (same pins as requirements.txt).
$(WHEELS)/.deps.stamp: $(VENV)/.stamp requirements.txt
	mkdir -p $(WHEELS)
	$(PIP) download --quiet --no-deps --only-binary=:all: --python-version 3.11 \
	  --platform manylinux_2_28_x86_64 --platform manylinux2014_x86_64 --platform manylinux_2_17_x86_64 \
	  -d $(WHEELS) $$(grep -E '^(embreex|OpenEXR|flip-evaluator)==' requirements.txt)
	touch $@

extension: $(ZIP)
$(ZIP): $(WHEELS)/.core.stamp $(WHEELS)/.deps.stamp $(ADDON_SRC)
	$(PY) tools/build_extension.py $(WHEELS) dist

# Sample scenes are committed; rebuild any that are missing (or after editing the generator: make -B scenes).
scenes: $(BLENDS)
sample_blends/%.blend: | $(ZIP)
	$(PY) sample_blends/make_scenes.py $*

render: $(ZIP) $(SCENE)
	$(PY) tools/render_sample.py $(SCENE) out

# Lightcuts against Cycles on one scene: images, differences, report (out/compare/<scene>/).
compare: $(ZIP) $(SCENE)
	$(PY) -m lightcuts_addon.compare $(SCENE) $(COMPARE_ARGS)

# The README's "Lightcuts against Cycles" table and chart (bench/results/compare_cycles.*), all sample scenes.
compare-all: $(ZIP) $(BLENDS)
	$(PY) -m lightcuts_addon.compare $(BLENDS) --sweep --percent 50 --reference-samples 512 --out out/compare --summary bench/results --readme README.md

test-rust:
	cd core && cargo test --release

test-python: $(ZIP) $(BLENDS)
	$(PY) -m pytest -q tests

test: $(ZIP) $(BLENDS) test-rust test-python

bench: $(ZIP) $(BLENDS)
	$(PY) bench/throughput.py

clean:
	rm -rf build dist out core/target
