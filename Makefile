# MeshOn developer commands. `make demo` and `make test` set everything up on first use.
SHELL := /bin/bash
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.meshon-installed
TORCH := torch==2.13.0
DEB_PACKAGES := libusb-1.0-0 libgl1 libgomp1 libx11-6   # shared libraries the Open3D and FCPW wheels link against
# the headless browser of the viewer.html test
TEST_DEB_PACKAGES := chromium
# three.js of viewer.html, from the npm registry (0.170: its module build is one self-contained file)
THREE_VERSION := 0.170.0
THREE_DIR := vendor/three

.PHONY: help setup system-deps vendor demo server server-stop test test-all lint benchmark check-examples check-scenarios bench bench-distance bench-step4 clean

help:  ## list the targets
	@grep -E '^[a-z-]+:.*## ' $(MAKEFILE_LIST) | sed 's/:.*## /\t/'

setup: $(STAMP)  ## create .venv (torch first, then meshon with dev extras)

$(STAMP): pyproject.toml
	@$(MAKE) --no-print-directory system-deps vendor
	$(PYTHON) -m venv $(VENV)
	echo "$(TORCH)" > $(VENV)/constraints.txt
	$(BIN)/pip install --quiet "$(TORCH)"
	$(BIN)/pip install --quiet -c $(VENV)/constraints.txt -e ".[dev]"
	touch $(STAMP)

system-deps:  ## install (as root) or demand the Debian packages Open3D needs (and, as root, Chromium for the tests)
	@if ! command -v dpkg >/dev/null; then \
	  echo "note: not a Debian system; make sure the libraries of: $(DEB_PACKAGES) are installed"; exit 0; fi; \
	missing=""; for p in $(DEB_PACKAGES); do dpkg -s $$p >/dev/null 2>&1 || missing="$$missing $$p"; done; \
	optional=""; for p in $(TEST_DEB_PACKAGES); do dpkg -s $$p >/dev/null 2>&1 || optional="$$optional $$p"; done; \
	if [ -z "$$missing$$optional" ]; then exit 0; fi; \
	if [ "$$(id -u)" = 0 ]; then apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq $$missing $$optional; \
	elif [ -n "$$missing" ]; then echo "error: Open3D and FCPW need the Debian packages:$$missing"; \
	     echo "       install them with: sudo apt-get install -y$$missing"; exit 1; \
	else echo "note: the viewer.html browser test is skipped without:$$optional (sudo apt-get install -y$$optional)"; fi

THREE_STAMP := $(THREE_DIR)/.vendored-$(THREE_VERSION)-gltf
vendor: $(THREE_STAMP)  ## three.js for viewer.html, from the npm registry (npm pack; checked against its published integrity)

$(THREE_STAMP):
	@command -v npm >/dev/null || { echo "error: viewer.html needs three.js from the npm registry: install npm (sudo apt-get install -y npm)"; exit 1; }
	rm -rf $(THREE_DIR) && mkdir -p $(THREE_DIR)
	tmp=$$(mktemp -d) && (cd $$tmp && npm pack --silent three@$(THREE_VERSION) >/dev/null && tar xzf three-$(THREE_VERSION).tgz) && \
	  cp $$tmp/package/build/three.module.min.js $$tmp/package/examples/jsm/controls/OrbitControls.js \
	     $$tmp/package/examples/jsm/loaders/GLTFLoader.js $$tmp/package/examples/jsm/utils/BufferGeometryUtils.js \
	     $$tmp/package/LICENSE $(THREE_DIR)/ && \
	  rm -rf $$tmp
	echo "three@$(THREE_VERSION) (MIT, see LICENSE)" > $@

demo: $(STAMP)  ## fit the MakeHuman fedora on the MakeHuman head; outputs in outputs/demo
	$(BIN)/python -m flows.compose example=hat_head_makehuman output_dir=outputs/demo

server: $(STAMP)  ## a long-lived Prefect server that every later command uses (fast cached re-runs); stop: make server-stop
	$(BIN)/python -m flows.server start

server-stop: $(STAMP)  ## stop the server of make server
	$(BIN)/python -m flows.server stop

test: $(STAMP) lint  ## lint, import layers, type check, then the test suite (CPU, under 10 minutes)
	$(BIN)/python -m pytest -q -n 2 --dist worksteal

benchmark: $(STAMP)  ## every built-in example x every method (ours, ablation, 4 baselines): tables + report in outputs/benchmark/
	$(BIN)/python -m flows.benchmark dataset=demo

lint: $(STAMP)  ## ruff, the import-layer contracts (pyproject.toml) and mypy on meshon/
	$(BIN)/ruff check meshon tasks flows evaluation tests benchmarks data/scripts
	$(BIN)/lint-imports
	$(BIN)/mypy

check-examples: $(STAMP)  ## run every built-in example and check it independently (ipctk, libigl)
	$(BIN)/python -m benchmarks.check_examples

check-scenarios: $(STAMP)  ## hard cases built in code (snug ring, self-intersecting base, open sheet, mm, 428k faces)
	$(BIN)/python -m benchmarks.scenarios

bench: $(STAMP)  ## speed benchmark of initialization + Steps 1-3 (results in docs/benchmarks/)
	$(BIN)/python -m benchmarks.rigid_pipeline

bench-distance: $(STAMP)  ## distance-engine scaling, 10k-2M base faces, vs brute force and the paper's BVH (~10 min)
	$(BIN)/pip install --quiet -c $(VENV)/constraints.txt -e ".[bench]"
	$(BIN)/python -m benchmarks.distance_scaling

bench-step4: $(STAMP)  ## 500 Step-4 iterations, 8646-vertex accessory on a 107k-face base
	$(BIN)/python -m benchmarks.step4_elastic

clean:
	rm -rf outputs multirun .meshon_store
