# Two commands do everything on a fresh machine with Python 3.11:
#   make book   set up .venv, build the HTML book into _build/html
#   make test   set up .venv, run the unit tests, nbval over every notebook, and the browser
#               check of the built book (headless Chromium)
# Also: make book-student (the edition without solutions, in _build/student/_build/html),
#       make notebooks (re-execute every chapter in quick mode), make assets (the book's JS),
#       make lab (JupyterLab on notebooks/, with the project's kernel: move the sliders),
#       make assignments (the graded course assignments: _build/assignments/<name>/{student,autograder}).
PYTHON ?= python3
VENV   ?= .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.minirt-installed
KERNEL := $(VENV)/share/jupyter/kernels/python3/kernel.json
# numpy's OpenBLAS starts a thread per core and spins them while waiting. Beside a second test worker
# (or grader, or sweep run) on a 2-core machine that made the exact regret searches about 10 times
# slower: one grading of the delay_regret assignment took 97 s with it and 26 s without (beside two
# sweep runs). Set OPENBLAS_NUM_THREADS in the environment to override.
export OPENBLAS_NUM_THREADS ?= 1

.PHONY: book book-student check-book browser-check assets figures test unit nbval notebooks venv lab assignments clean

venv: $(STAMP) $(KERNEL)

$(STAMP): requirements.txt pyproject.toml
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --disable-pip-version-check -r requirements.txt
	$(BIN)/python -m pip install --quiet --disable-pip-version-check --no-deps --no-build-isolation -e .
	touch $(STAMP)

# The notebooks' kernel (python3) is the venv's Python, shown as "minirt" in JupyterLab's kernel picker.
# Every target that runs a kernel (unit, nbval, notebooks, lab) needs it made with the install, so that it
# is never older than the stamp: a test's clean copy (a link to this venv) would rewrite it otherwise.
$(KERNEL): $(STAMP)
	$(BIN)/python -m ipykernel install --sys-prefix --name python3 --display-name "minirt" >/dev/null

# MathJax, RequireJS and the widget manager, served from _static (pinned npm tarballs)
assets: $(STAMP)
	$(BIN)/python scripts/fetch_assets.py

# the prose pages' figures (book/figures/, not committed), drawn by the installed minirt
figures: $(STAMP)
	$(BIN)/python scripts/book_figures.py book/figures

book: assets figures
	$(BIN)/jupyter-book build . --path-output . -W -n --keep-going

# The same book without the exercise solutions (sphinx-exercise's hide_solutions) and without the
# teacher's page (book/course.md); pages say which edition they are in (book/_ext's edition blocks)
book-student: assets figures
	$(BIN)/python -c "import yaml; c = yaml.safe_load(open('_config.yml')); \
	c['title'] += ' (student edition)'; c['sphinx']['config']['hide_solutions'] = True; \
	yaml.safe_dump(c, open('_config_student.yml', 'w'), allow_unicode=True, sort_keys=False)"
	grep -v '^      - file: book/course$$' _toc.yml > _toc_student.yml   # the teacher's page stays out
	$(BIN)/jupyter-book build . --config _config_student.yml --toc _toc_student.yml --path-output _build/student -W -n --keep-going

# Open every page of the built book in headless Chromium; screenshots in _build/screenshots.
# Also checks that the student edition keeps the exercises and drops the solutions.
# It fails on any code block, printout or table wider than the text column at a 1280 px window;
# CHECK_BOOK_ARGS=--allow-wide reports those as notes instead (e.g. while reworking a chapter).
CHECK_BOOK_ARGS ?=
check-book: book book-student
	$(MAKE) --no-print-directory browser-check

# the browser check alone, on books already built
browser-check: $(STAMP)
	$(BIN)/python scripts/check_book.py _build/html --screenshots _build/screenshots \
		--student _build/student/_build/html $(CHECK_BOOK_ARGS)

# The stages one after the other (the first failure stops the rest), with their times at the end.
test:
	$(PYTHON) scripts/stages.py venv unit nbval book book-student browser-check

# The unit tests run on every core (pytest-xdist), a test file per worker (tests/conftest.py groups
# each file's tests, so that its module fixtures, e.g. the archives' re-runs, are built once), except
# where a file names groups of its own: tests/test_assignments.py grades each assignment in its own.
# The 20 slowest tests are listed at the end, to show where the suite spends its time.
unit: $(STAMP) $(KERNEL)
	$(BIN)/python -m pytest -q -n auto --dist loadgroup --durations=20 tests

# nbval over every notebook under two of torch's CPU kernel sets at once (one thread each): a stored
# output that only one of them reproduces would fail on another CPU. NBVAL_CAPABILITIES picks them.
NBVAL_CAPABILITIES ?= default avx2
nbval: $(STAMP) $(KERNEL)
	$(BIN)/python scripts/nbval.py $(NBVAL_CAPABILITIES)

# Re-execute every notebook in quick mode and store its outputs (and widget state);
# NOTEBOOKS names fewer, e.g. make notebooks NOTEBOOKS=notebooks/01_pipelining.ipynb
NOTEBOOKS ?= notebooks/*.ipynb
notebooks: $(STAMP) $(KERNEL)
	$(BIN)/python scripts/run_notebooks.py $(NOTEBOOKS)

# JupyterLab on the chapters; its python3 kernel ("minirt") is .venv's Python, with minirt installed.
# (--allow-root only where make runs as root, as in containers.)
# LAB_ARGS passes options, e.g. make lab LAB_ARGS="--no-browser --port 8890".
lab: $(STAMP) $(KERNEL)
	$(BIN)/jupyter-lab --notebook-dir=notebooks $(if $(filter 0,$(shell id -u)),--allow-root) $(LAB_ARGS)

# The course assignments (Otter-Grader masters in assignments/, hidden tests in grading.py beside each):
# the student notebook and the autograder of each; otter assign checks the public tests against the
# solutions, and the reference's answers to the hidden tests are computed, while it builds.
assignments: $(STAMP)
	$(BIN)/python scripts/build_assignments.py --out _build/assignments

clean:
	rm -rf _build
