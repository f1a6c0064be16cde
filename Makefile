# Discontinuity Mesh: developer entry points. Needs Python 3.11 (bpy 5.0.1 is built for it).
PYTHON ?= python3.11
VENV := .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.installed

.PHONY: demo test build bench scenes clean

$(STAMP): requirements-dev.txt
	@command -v $(PYTHON) >/dev/null 2>&1 || { echo "error: $(PYTHON) not found (bpy 5.0.1 needs Python 3.11)"; exit 1; }
	$(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --upgrade pip
	$(PY) -m pip install -r requirements-dev.txt
	touch $(STAMP)

# The main job on a bundled sample scene: output .blend, PNG preview and stats under out/.
demo: $(STAMP)
	mkdir -p out
	$(PY) addon/cli.py sample_scenes/box_on_floor.blend --out out/box_on_floor_dm.blend \
	    --png out/box_on_floor_dm.png --stats out/box_on_floor_dm.json
	@echo "wrote out/box_on_floor_dm.blend, out/box_on_floor_dm.png, out/box_on_floor_dm.json"

# The whole test suite.
test: $(STAMP)
	$(PY) -m pytest

# The installable extension zip under dist/ (Blender's own builder, from the bpy wheel).
build: $(STAMP)
	$(PY) tools/build_extension.py --out dist

bench: $(STAMP)
	$(PY) -m benchmarks.irradiance
	$(PY) -m benchmarks.flatland
	$(PY) -m benchmarks.d1
	$(PY) -m benchmarks.peer_agreement
	$(PY) -m benchmarks.cell_completeness
	$(PY) -m benchmarks.arrangement
	-$(PY) -m benchmarks.mesh_error
	$(PY) -m benchmarks.propagation
	$(PY) -m benchmarks.d1_update_stability

# Rebuild the committed sample .blend files.
scenes: $(STAMP)
	$(PY) sample_scenes/build_scenes.py

clean:
	rm -rf out dist .pytest_cache
