# Each user-facing target sets up what it needs: on a fresh machine `make demo` or `make test` is one command.
VENV   ?= .venv
PYTHON ?= python3
PY     := $(VENV)/bin/python
KPAM   := $(VENV)/bin/kpamctl
STAMP  := $(VENV)/.installed

.PHONY: setup demo lint test test-all bench clean

setup: $(STAMP)

$(STAMP): pyproject.toml scripts/ensure-system-deps.sh
	scripts/ensure-system-deps.sh
	test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet -e '.[dev,physics,ray]'
	touch $(STAMP)

demo: setup
	$(KPAM) validate specs/*.yaml
	mkdir -p out/demo
	$(KPAM) plan specs/mug_in_box.yaml --rgbd examples/mug_in_box.npz -o out/demo/trajectory.json --viz out/demo/plan.html
	$(KPAM) check out/demo/trajectory.json --truth examples/mug_in_box.truth.npz
	@echo "demo outputs: out/demo/trajectory.json (judged above against examples/mug_in_box.truth.npz), out/demo/plan.html (open it in a browser)"

# Lint, layer contracts and types (pyproject.toml, [tool.ruff], [tool.importlinter] and [tool.mypy]):
# no import points up a layer; mypy checks the package's annotations.
lint: setup
	$(VENV)/bin/ruff check kpamctl
	$(VENV)/bin/lint-imports
	$(VENV)/bin/mypy kpamctl

test: setup lint
	$(PY) -m pytest -q

test-all: setup
	$(PY) -m pytest -m ''

clean:
	rm -rf $(VENV) build dist .pytest_cache
