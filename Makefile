# Lightcuts for Blender. `make render` and `make test` do all set-up on a fresh machine;
# every step is skipped when its outputs are newer than its inputs.

PYTHON_SYS ?= python3.11
VENV       := .venv
PY         := $(VENV)/bin/python
PIP        := $(VENV)/bin/pip
WHEELS     := build/wheels
VERSION    := $(shell sed -n 's/^version = "\(.*\)"/\1/p' blender_manifest.toml)
ZIP        := dist/lightcuts-$(VERSION).zip
CORE_SRC   := $(shell find core/src -name '*.rs' -o -name '*.bin') core/Cargo.toml core/Cargo.lock core/pyproject.toml
ADDON_SRC  := $(shell find lightcuts_addon -name '*.py') blender_manifest.toml tools/build_extension.py
SCENES     := cornell_box spot_and_sun many_lights hdri_objects sun_sky
BLENDS     := $(SCENES:%=sample_blends/%.blend)
SCENE      ?= sample_blends/cornell_box.blend

.PHONY: all venv core extension scenes render compare compare-all validate test test-rust test-python lint golden bench convergence \
	clean blender-cli compat-venvs test-compat flamenco test-farm test-viewport

all: extension

venv: $(VENV)/.stamp
$(VENV)/.stamp: requirements.txt
	$(PYTHON_SYS) -m venv $(VENV)
	$(PIP) install --quiet --upgrade pip
	$(PIP) install --quiet -r requirements.txt
	touch $@

# The native core as one abi3 wheel (cp311 and up), linked with zig (ziglang from PyPI) against
# glibc 2.28 like Blender's own Linux builds: a wheel built for this machine's newer glibc would
# fail to import on older systems, and Blender's installer does not check the tag.
core: $(WHEELS)/.core.stamp
$(WHEELS)/.core.stamp: $(VENV)/.stamp $(CORE_SRC)
	mkdir -p $(WHEELS)
	rm -f $(WHEELS)/lightcuts_core-*.whl
	PATH=$(CURDIR)/$(VENV)/bin:$$PATH $(VENV)/bin/maturin build --quiet --release --zig \
	  --compatibility manylinux_2_28 -m core/Cargo.toml -o $(WHEELS)
	touch $@

# Pinned third-party wheels bundled in the extension (same pins as requirements.txt), one per
# Python the supported Blenders use: 3.11 (Blender 4.2-5.0) and 3.13 (5.1+). Blender installs
# the wheel matching its own Python; the core's abi3 wheel covers both.
BUNDLE_PYTHONS := 3.11 3.13
$(WHEELS)/.deps.stamp: $(VENV)/.stamp requirements.txt Makefile
	mkdir -p $(WHEELS)
	for v in $(BUNDLE_PYTHONS); do \
	  $(PIP) download --quiet --no-deps --only-binary=:all: --python-version $$v \
	    --platform manylinux_2_28_x86_64 --platform manylinux2014_x86_64 --platform manylinux_2_17_x86_64 \
	    -d $(WHEELS) $$(grep -E '^(embreex|OpenEXR|flip-evaluator|opencolorio)==' requirements.txt) || exit 1; \
	done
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

# The real-scene suite (not part of `make test`): scenes from public repositories (validate/scenes/*:
# import script + SOURCE; assets from the repository snapshots under /work/.mirror into LC_CACHE),
# Cycles (cached), REFERENCE and LIGHTCUTS -> out/validate/report.md, results.csv.
validate: $(ZIP)
	$(PY) validate/run.py $(VALIDATE_ARGS)

# Format, lints (with and without the Python bindings; clippy only where rustup installed it), tests.
test-rust:
	cd core && cargo fmt --check
	cd core && if cargo clippy --version >/dev/null 2>&1; then \
	  cargo clippy --release --all-targets -- -D warnings && \
	  PYO3_PYTHON=$(abspath $(PY)) cargo clippy --release --lib --features python -- -D warnings; \
	else echo "cargo clippy not installed: lints skipped"; fi
	cd core && cargo test --release

test-python: $(ZIP) $(BLENDS)
	$(PY) -m pytest -q tests

# Python lint (ruff.toml): pyflakes, pycodestyle, import order.
lint: $(VENV)/.stamp
	$(VENV)/bin/ruff check .

test: $(ZIP) $(BLENDS) lint test-rust test-python

# Re-record the golden image digests (tests/golden/images.json) after a change that is meant
# to change images; commit them with that change.
golden: $(ZIP) $(BLENDS)
	LC_UPDATE_GOLDEN=1 $(PY) -m pytest -q tests/test_golden.py

bench: $(ZIP) $(BLENDS)
	$(PY) bench/throughput.py

# Accuracy against time, against converged Cycles, on the sample scenes and the hard ones of
# bench/convergence_scenes.py (about an hour on 2 cores; references cached under LC_CACHE):
# bench/results/convergence.{csv,md,png} and the README table. CONVERGENCE_ARGS=--quick: a smoke run.
CONVERGENCE_ARGS ?=
convergence: $(ZIP) $(BLENDS)
	LC_CACHE=$(LC_CACHE) $(PY) bench/convergence.py --readme README.md $(CONVERGENCE_ARGS)

clean:
	rm -rf build dist out core/target

# ---------------------------------------------------------------------------------------------
# Other Blender versions and a real `blender` binary (README "Supported Blender versions").
# Everything big lives outside git under LC_CACHE; every step is skipped once done.
LC_CACHE   ?= /var/cache/lightcuts
BPY_OLD    ?= 4.2.23
BPY_NEW    ?= 5.3.0
PYTHON313  ?= $(shell for p in python3.13 $$HOME/.pyenv/versions/3.13*/bin/python3.13; do \
                $$p -c '' 2>/dev/null && { echo $$p; break; }; done)

# Debian trixie's blender package (4.3.x, Python 3.13) in a debootstrap chroot (~3 min, 1.8 GB).
blender-cli: $(LC_CACHE)/trixie-root/.lightcuts-ready
$(LC_CACHE)/trixie-root/.lightcuts-ready: tools/blender_cli.sh
	LC_CACHE=$(LC_CACHE) tools/blender_cli.sh setup

# bpy modules of other versions, each in its own venv (4.2 LTS: Python 3.11; 5.1+: Python 3.13).
compat-venvs: $(LC_CACHE)/venv-bpy-$(BPY_OLD)/.stamp $(LC_CACHE)/venv-bpy-$(BPY_NEW)/.stamp
$(LC_CACHE)/venv-bpy-$(BPY_OLD)/.stamp:
	$(PYTHON_SYS) -m venv $(@D)
	$(@D)/bin/pip install --quiet bpy==$(BPY_OLD)
	touch $@
$(LC_CACHE)/venv-bpy-$(BPY_NEW)/.stamp:
	@test -n "$(PYTHON313)" || { echo "Python 3.13 not found (set PYTHON313=...)"; exit 1; }
	$(PYTHON313) -m venv $(@D)
	$(@D)/bin/pip install --quiet bpy==$(BPY_NEW)
	touch $@

# Install the zip in bpy $(BPY_OLD), bpy $(BPY_NEW) and the trixie binary, render the sample scenes
# and an animation with LIGHTCUTS and REFERENCE, compare with bpy 5.0.1 (out/compat/report.md).
test-compat: $(ZIP) compat-venvs blender-cli
	LC_CACHE=$(LC_CACHE) $(PY) tools/compat_run.py --cache $(LC_CACHE) \
	  --bpy $(BPY_OLD)=$(LC_CACHE)/venv-bpy-$(BPY_OLD)/bin/python \
	  --bpy $(BPY_NEW)=$(LC_CACHE)/venv-bpy-$(BPY_NEW)/bin/python \
	  --binary trixie=tools/blender_cli.sh --out out/compat

# ---------------------------------------------------------------------------------------------
# A render farm on this machine (README "Render farms"): Flamenco 3.9 Manager and Workers built
# from the shared source (Go; modules from the Go module proxy; ~2 min, cached under LC_CACHE),
# the Workers' Blender is the trixie binary of blender-cli. Frames, tiled still, a failing frame,
# a -t 1 Worker and a killed Worker, each image checked bit for bit (out/farm/report.md).
FLAMENCO_SRC ?= /work/shared/vendor/flamenco/flamenco-src.tar.gz
flamenco:
	LC_CACHE=$(LC_CACHE) farm/build_flamenco.sh $(FLAMENCO_SRC)

test-farm: $(ZIP) blender-cli flamenco
	LC_CACHE=$(LC_CACHE) $(PY) farm/test_farm.py --cache $(LC_CACHE) --out out/farm

# Rendered shading, Material Preview and thumbnails in the trixie binary's real window (Xvfb, Mesa's
# llvmpipe): screenshots against final renders, timings (out/viewport/report.md).
test-viewport: $(ZIP) blender-cli
	LC_CACHE=$(LC_CACHE) $(PY) tools/viewport_run.py --cache $(LC_CACHE) --out out/viewport $(VIEWPORT_ARGS)
