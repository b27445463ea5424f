# Deformation Morph: `make demo` and `make test` set everything up themselves.
#
#   make test               the suite on Blender 5.0 (bpy 5.0.1 from PyPI)
#   make demo               build, keyframe and render the demo rig into out/
#   make bench              the benchmarks (figures beside reference runs)

BLENDER ?= 5.0
PYTHON ?= python3.11
VENV ?= .venv/$(BLENDER)
PY := $(VENV)/bin/python
REQ := requirements/blender-$(BLENDER).txt
STAMP := $(VENV)/.installed

.PHONY: test demo bench venv clean

venv: $(STAMP)

# The venv is made when missing or when its requirements change. A .pth file
# puts a link named after the extension id on sys.path, so `deformation_morph`
# imports from this checkout whatever the checkout's folder is called.
$(STAMP): $(REQ) requirements/bench.txt requirements/cluster.txt
	@command -v $(PYTHON) >/dev/null || { echo "need $(PYTHON) on PATH"; exit 1; }
	$(PYTHON) -m venv $(VENV)
	$(PY) -m pip install -q --upgrade pip
	$(PY) -m pip install -q -r $(REQ) -r requirements/bench.txt -r requirements/cluster.txt
	mkdir -p $(VENV)/src
	ln -sfn $(CURDIR) $(VENV)/src/deformation_morph
	$(PY) -c "import site,sys; open(site.getsitepackages()[0]+'/deformation_morph_src.pth','w').write(sys.argv[1]+'\n')" $(abspath $(VENV))/src
	touch $@

test: $(STAMP)
	$(PY) -m pytest -q tests

demo: $(STAMP)
	$(PY) scripts/demo.py --out out

BENCHMARKS := bench_morph bench_correspond bench_closest bench_live_wrap bench_scale bench_parts bench_parts_rig bench_drive bench_transfer bench_transfer_keys bench_meshfile bench_bridge bench_batch

bench: $(STAMP)
	@for b in $(BENCHMARKS); do echo "### benchmarks/$$b.py"; $(PY) benchmarks/$$b.py || exit 1; done

clean:
	rm -rf out dist .pytest_cache

# Extension zips into dist/, one per platform and Python with only its own
# wheels (scipy, cholespy): *-py311-* for Blender 4.2-5.0, *-py313-* for 5.1+.
# Each is validated and its file list checked. Wheels are downloaded with pip
# into wheels/ (git-ignored) the first time.
.PHONY: extension
extension: $(STAMP)
	$(PY) scripts/build_extension.py build --out dist
