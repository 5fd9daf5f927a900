VENV := .venv
STAMP := $(VENV)/.installed

.PHONY: check test

# The main job: prove, hunt corner cases, replay, write reports/.
check: $(STAMP)
	$(VENV)/bin/mergeproof check

# Lint, the default tests (pyproject: not marked slow), then the long ones: the proof
# over every shape and the mutation score.  CI (.ci/run) runs this target.
test: $(STAMP)
	$(VENV)/bin/ruff check .
	$(VENV)/bin/pytest -q
	$(VENV)/bin/pytest -q -m slow

$(VENV)/bin/python:
	python3 -m venv $(VENV)

# Re-install only when the project metadata changes; the editable install picks up code edits.
$(STAMP): pyproject.toml | $(VENV)/bin/python
	$(VENV)/bin/python -m pip install -q --disable-pip-version-check -e '.[test]'
	touch $@
