# Assimilate developer entry points.  Environments: tools/testenv.py (pins in tools/requirements/).
#   make test                 all envs (engine + blender-4.2/4.5/5.0/5.1/5.2); ARGS="-k foo -x" goes to pytest
#   make test ENVS=engine     only some envs (space separated)
#   make demo / bench / extension / clean / distclean

PYTHON  ?= python3
TESTENV := $(PYTHON) tools/testenv.py
ARGS    ?=
ENVS    ?=

.PHONY: test demo bench extension validate-extension envs clean distclean

test:
	$(TESTENV) test $(foreach e,$(ENVS),--env $(e)) $(if $(ARGS),-- $(ARGS))

envs:
	$(TESTENV) ensure

# Newest Blender first; falls back to blender-5.0 when no Python 3.13 is available. The paper's
# experiment, then the same walk onto a child's rig the demo makes (its own proportions and masses).
demo:
	PY=$$($(TESTENV) python blender-5.2 blender-5.0) && "$$PY" -m assimilate run $(ARGS) && \
	"$$PY" -m assimilate run --target-body child --preset child --out out/assimilate-child.blend $(ARGS)

# The Generate button in Blender 5.2 (5.0 without Python 3.13) first, then the engine: its JSON line stays last.
bench:
	BPY=$$($(TESTENV) python blender-5.2 blender-5.0) && "$$BPY" tools/bench_blender.py
	PY=$$($(TESTENV) python engine) && "$$PY" tools/bench.py $(ARGS)

# Downloads the scipy wheels listed in blender_manifest.toml into wheels/ and runs
# Blender's own builder (blender_ext.py from the bpy wheel) -> dist/*.zip, one per platform.
extension:
	$(PYTHON) tools/extension.py build

validate-extension:
	$(PYTHON) tools/extension.py validate

clean:
	rm -rf dist build wheels out .pytest_cache
	find . -path ./.venv -prune -o -path ./.git -prune -o -name __pycache__ -type d -print -exec rm -rf {} +

distclean: clean
	rm -rf .venv
