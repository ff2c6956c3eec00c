# SceneScript for Blender — the everyday commands. Every target sets up .venv first.
PYTHON ?= python3.11
VENV   := .venv
PY     := $(VENV)/bin/python
STAMP  := $(VENV)/.setup-done

.PHONY: setup demo test bench extension clean

setup: $(STAMP)

$(STAMP): requirements-dev.txt requirements-open3d.txt pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet -r requirements-dev.txt
	$(PY) -m pip install --quiet --no-deps -r requirements-open3d.txt
	$(PY) -m pip install --quiet --no-deps --no-build-isolation -e .
	touch $(STAMP)

demo: setup
	$(PY) tools/demo.py

# pytest exits 5 when it collected nothing: that is a failure, not a pass.
test: setup
	$(PY) -m pytest -q tests; status=$$?; \
	if [ $$status -eq 5 ]; then echo "no tests were collected" >&2; exit 1; fi; exit $$status

bench: setup
	@for f in benchmarks/bench_*.py; do echo "== $$f"; $(PY) $$f || exit 1; done

extension: setup
	$(PY) tools/build_extension.py

clean:
	rm -rf build dist out
