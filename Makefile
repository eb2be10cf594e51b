# Every target that runs code first creates/refreshes .venv from constraints.txt.
VENV   ?= .venv
PY     := $(VENV)/bin/python
STAMP  := $(VENV)/.installed-stamp
SYSPY  ?= python3

.PHONY: install test run lint bench bench-sb3 clean

install: $(STAMP)

$(STAMP): pyproject.toml constraints.txt
	test -x $(PY) || $(SYSPY) -m venv $(VENV)
	PIP_CONSTRAINT=$(CURDIR)/constraints.txt $(PY) -m pip install -q -c constraints.txt -e '.[dev]'
	touch $(STAMP)

test: $(STAMP)
	$(PY) -m pytest -q

run: $(STAMP)
	$(VENV)/bin/lrprl-train

lint: $(STAMP)
	$(PY) -m ruff check lrprl tests bench
	$(PY) -m ruff format --check lrprl tests bench

bench: $(STAMP)
	$(PY) bench/train_throughput.py

# The same benchmark plus Stable-Baselines3's SAC, from a side environment (.venv-sb3) that sees
# .venv's packages and adds only SB3 (and pandas) on top.
SB3 := .venv-sb3
bench-sb3: $(STAMP)
	test -x $(SB3)/bin/python || $(SYSPY) -m venv $(SB3)
	printf '%s\n%s\n' "$$($(PY) -c 'import sysconfig; print(sysconfig.get_paths()["purelib"])')" "$(CURDIR)" \
	  > "$$($(SB3)/bin/python -c 'import sysconfig; print(sysconfig.get_paths()["purelib"])')/lrprl-main.pth"
	$(SB3)/bin/python -m pip install -q -c constraints.txt stable-baselines3 pandas
	$(SB3)/bin/python bench/train_throughput.py --sb3

clean:
	rm -rf $(VENV) $(SB3) outputs runs .pytest_cache .ruff_cache *.egg-info
	find multirun -mindepth 1 ! -name README.md -exec rm -rf {} +
	find . -name __pycache__ -type d -prune -exec rm -rf {} +
