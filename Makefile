# Every target that runs code first creates/refreshes .venv from constraints.txt.
VENV   ?= .venv
PY     := $(VENV)/bin/python
STAMP  := $(VENV)/.installed-stamp
SYSPY  ?= python3

.PHONY: gl faithfulness-agents test-slow test-torch211 gpu-bundle gpu-check-cpu explain-agents slurm-up slurm-down install test test-fast run video study-fetch-reach study-fetch-reach-explain study-fetch-reach-evaluate study-fetch-reach-faithfulness study-fetch-reach-critics study-fetch-reach-report study-fetch-reach-adapt study-fetch-reach-laptop study-walker2d-explain study-walker2d-gn study-walker2d-gn-walk study-walker2d-evaluate-a study-walker2d-evaluate-b study-walker2d-evaluate-c study-walker2d-evaluate-d study-walker2d-evaluate-30 study-walker2d-faithfulness study-walker2d-report adaptation-demo adaptation-fetch-reach adaptation-walker2d lint bench bench-sb3 clean paper-walker2d paper-fetch-reach report

TRAIN    := $(VENV)/bin/lrprl-train
EXPLAIN  := $(VENV)/bin/lrprl-explain
REPORT   := $(VENV)/bin/lrprl-report
VIDEO    := $(VENV)/bin/lrprl-video
LAUNCHER ?= local   # local (joblib, parallel on this machine) | slurm | basic (sequential)
LAUNCH   := $(if $(filter basic,$(strip $(LAUNCHER))),,hydra/launcher=$(strip $(LAUNCHER))) $(ARGS)
ARGS     ?=         # extra overrides for every lrprl-train of a target, e.g. ARGS="budget=smoke"
SLURM_DIR ?= /tmp/lrprl-slurm

install: $(STAMP) gl

# Headless rendering (lrprl-video, make run, the render tests): MuJoCo's EGL backend over Mesa's
# software EGL, from Debian's packages where it is missing (as root; otherwise one line says what
# to install). CI requires it (.ci/run: LRPRL_RENDER=required), so the render tests never skip there.
GL_PACKAGES := libegl1 libegl-mesa0 libgl1-mesa-dri
gl:
	@ldconfig -p | grep -q libEGL_mesa || { [ "$$(id -u)" = 0 ] && command -v apt-get >/dev/null && \
	  { DEBIAN_FRONTEND=noninteractive apt-get install -y -q --no-install-recommends $(GL_PACKAGES) >/dev/null 2>&1 || \
	    { apt-get update -q >/dev/null 2>&1 && DEBIAN_FRONTEND=noninteractive \
	      apt-get install -y -q --no-install-recommends $(GL_PACKAGES) >/dev/null 2>&1; }; }; } || \
	  echo "no headless GL here (Mesa's EGL): lrprl-video cannot render; install $(GL_PACKAGES)" >&2

# uv installs the pinned packages (downloads and unpacking on every core), looking where pip looks
# for local wheels (a CPU torch wheel): PIP_FIND_LINKS, or pip's own configuration. Then two
# interpreters at once import what the apps and the tests import — the torch side, and the rest
# (the reports, the launchers, pytest) — which writes the bytecode of those ~4 400 modules of the
# venv's 15 600 (anything else is compiled when first imported): a fresh install took 24 s on 2
# cores, 32 s with uv compiling every file (--compile-bytecode).
UV := $(VENV)/bin/uv
FIND_LINKS = $(or $(PIP_FIND_LINKS),$(shell $(SYSPY) -m pip config get global.find-links 2>/dev/null))
IMPORT = PYTHONDONTWRITEBYTECODE= $(PY) -c 'import importlib, sys; [importlib.import_module(m) for m in sys.argv[1:]]'
WITH_TORCH := lrprl.sac lrprl.explain.relevance lrprl.explain.faithfulness lrprl.explain.attribution lrprl.explain.render
WITHOUT_TORCH := lrprl.apps.train lrprl.apps.explain lrprl.apps.faithfulness lrprl.apps.report \
	lrprl.apps.video lrprl.apps.inspect lrprl.analysis.report lrprl.envs.entities \
	submitit hydra_plugins.hydra_joblib_launcher.joblib_launcher \
	hydra_plugins.hydra_submitit_launcher.submitit_launcher statsmodels.api scipy.stats pytest xdist
$(STAMP): pyproject.toml constraints.txt
	test -x $(PY) || $(SYSPY) -m venv $(VENV)
	test -x $(UV) || $(PY) -m pip install -q -c constraints.txt uv
	$(UV) pip install -q --python $(PY) -c constraints.txt -b constraints.txt \
		$(foreach d,$(FIND_LINKS),--find-links $(d)) -e '.[dev]'
	$(IMPORT) $(WITH_TORCH) & torch=$$!; $(IMPORT) $(WITHOUT_TORCH) && wait $$torch
	touch $(STAMP)

# the suite on TEST_JOBS workers (pytest-xdist), test by test, but the SLURM module on one worker
# (xdist_group: its cluster is started once); the 25 slowest tests listed at the end
TEST_JOBS ?= 2
test: $(STAMP) gl
	$(PY) -m pytest -q -n $(TEST_JOBS) --dist loadgroup --durations=25

# The suite against torch 2.11 (the oldest torch the pinned torchrl 0.15 / tensordict 0.15 take,
# and the GPU machines' build) in a side environment: constraints.txt with torch replaced.
T211 := .venv-torch211
test-torch211:
	test -x $(T211)/bin/python || $(SYSPY) -m venv $(T211)
	sed 's/^torch==.*/torch==2.11.0/' constraints.txt > $(T211)/constraints.txt
	PIP_CONSTRAINT=$(CURDIR)/$(T211)/constraints.txt $(T211)/bin/python -m pip install -q -c $(T211)/constraints.txt -e '.[dev]'
	$(T211)/bin/python -c "import torch, torchrl, tensordict; print('torch', torch.__version__, 'torchrl', torchrl.__version__, 'tensordict', tensordict.__version__)"
	$(T211)/bin/python -m pytest -q -n $(TEST_JOBS) --dist loadscope $(PYTEST_ARGS)

# The offline bundle for a GPU machine without internet (Python 3.12, torch 2.11 already there):
# every other wheel lrprl needs, exact versions, in gpu-bundle/ (an error above 60 MiB).
gpu-bundle: $(STAMP)
	$(PY) bench/gpu_bundle.py --out gpu-bundle --python-version 3.12

# bench/gpu_check.sh as the GPU machine runs it, here on the CPU: the bundle's CPython 3.11 twin
# installed into a clean target, run by a side environment that holds only what that machine
# has (torch 2.11, numpy, scipy, pandas, matplotlib, tqdm, imageio, pytest)
TWIN := .venv-gpu-twin
gpu-check-cpu: $(STAMP)
	$(PY) bench/gpu_bundle.py --out gpu-bundle-py311 --python-version 3.11
	test -x $(TWIN)/bin/python || $(SYSPY) -m venv $(TWIN)
	sed 's/^torch==.*/torch==2.11.0/' constraints.txt > $(TWIN)/constraints.txt
	$(TWIN)/bin/python -m pip install -q -c $(TWIN)/constraints.txt torch numpy scipy pandas matplotlib tqdm imageio pytest
	PY=$(TWIN)/bin/python bash bench/gpu_check.sh --device cpu --bundle gpu-bundle-py311 --out gpu_check_cpu.txt

# A one-node SLURM cluster on this machine (root; installs Debian's packages where missing)
slurm-up:
	bash tests/slurm/cluster.sh up $(SLURM_DIR)

slurm-down:
	bash tests/slurm/cluster.sh down $(SLURM_DIR)

# The committed explained GN agents (result.json + actor.pt per seed) explained again without
# training: heatmap, importances and relevance.json in multirun/explain_agents (under a minute)
AGENTS ?= docs/results/fetch_reach_recipe/gn
explain-agents: $(STAMP)
	$(EXPLAIN) runs=[$(AGENTS)] episodes=20 log_to_runs=false training=false out=multirun/explain_agents

# Test-time faithfulness of the committed GN agents (lrprl-faithfulness: every entity replaced by
# a zero / mean reference, paired episodes, deletion curves, 9 attribution methods): ~15 min
faithfulness-agents: $(STAMP)
	$(VENV)/bin/lrprl-faithfulness runs=[$(AGENTS)] out=multirun/faithfulness_agents

# the unit tests only (no training): under a minute on 2 cores
test-fast: $(STAMP)
	$(PY) -m pytest -q -m fast

# the tests that train, sweep or launch a cluster (the complement of test-fast)
test-slow: $(STAMP)
	$(PY) -m pytest -q -n $(TEST_JOBS) --dist loadgroup -m slow

# The whole pipeline at a reduced scale (FetchReachJoint, gravity compensated): GN agents,
# their LRP explanation, the occlusion + blocking sweep with MLP agents, the report.
# A failed sweep job does not stop the report ("-"): the report lists it.
# First, in seconds, the committed GN agents that reach the goal (docs/results/fetch_reach_recipe/gn):
# their explanation and one of them on video; then the demo-scale pipeline, whose agents train
# 2 000 frames and cannot learn the task in that.
run: $(STAMP) gl
	$(EXPLAIN) runs=[$(AGENTS)] episodes=20 log_to_runs=false training=false out=multirun/trained_agents/explain
	$(VIDEO) run=$(AGENTS)/seed0 out=multirun/trained_agents/video
	$(TRAIN) -m +experiment=demo_explanation $(LAUNCH)
	$(EXPLAIN) runs=[multirun/demo_explanation] episodes=5
	$(VIDEO) run=multirun/demo_explanation/fetch_reach/gn/standard/seed0 out=multirun/demo_explanation/video
	-$(TRAIN) -m +experiment=demo_evaluation $(LAUNCH)
	$(REPORT) sweeps=[multirun/demo_evaluation] relevance=multirun/demo_explanation/explain/relevance.json out=multirun/demo_report
	@echo "Trained agents (the 10 committed GN-SAC agents, 45k frames, success 0.67; seed0 reaches in 97 %): multirun/trained_agents/explain/heatmap.png, importance.png; on the robot: multirun/trained_agents/video/"
	@echo "Demo scale (2 000 frames: the pipeline end to end, agents not trained to reach): multirun/demo_report/report.md (figures beside it); multirun/demo_explanation/explain/, video/"

# The converged FetchReachJoint study (docs/results/fetch_reach_recipe/): agents that reach the
# goal (SAC with initial temperature 0.05, discount 0.95), in three phases that each commit their
# outputs there; each phase needs only the committed outputs of the one before.
RECIPE := docs/results/fetch_reach_recipe
study-fetch-reach-explain: $(STAMP)   # 10 GN 64/32 seeds x 45k frames, their weights, LRP (20 episodes each)
	-$(TRAIN) -m +experiment=converged_fetch_reach_explanation $(LAUNCH)
	bash $(RECIPE)/publish.sh explain
study-fetch-reach-evaluate: $(STAMP)  # 16 settings x 10 MLP 64-64 seeds x 45k frames in 6 packed ensembles
	-$(TRAIN) -m +experiment=converged_fetch_reach_evaluation $(LAUNCH)
	bash $(RECIPE)/publish.sh evaluate
study-fetch-reach-faithfulness: $(STAMP)  # test-time faithfulness of the committed GN and MLP agents (~40 min)
	bash $(RECIPE)/publish.sh faithfulness
study-fetch-reach-critics: $(STAMP)   # the 10 standard MLP agents again, keeping their critics (one pack, ~25 min), and their faithfulness with the critic's predictors (~30 min)
	-$(TRAIN) -m +experiment=converged_fetch_reach_evaluation 'ensemble.settings=[standard]' ensemble.size=10 seed=0 torch_threads=1 $(LAUNCH)
	bash $(RECIPE)/publish.sh critics
study-fetch-reach-report: $(STAMP)    # the report of the committed runs, relevance and faithfulness (seconds)
	bash $(RECIPE)/publish.sh report
	@echo "Report: $(RECIPE)/report/report.md"
# Fault adaptation from the converged agents: the standard MLP agents of seeds 5-9 (trained, or
# reused when done, with their checkpoints), each of the 3 critical joints broken in both lock
# modes: 30 runs x 45k frames in 2 packs (~40 min on 2 cores, side by side); from scratch is the evaluation's
# committed blocking runs of the same seeds (the same training but for init_from)
study-fetch-reach-adapt: $(STAMP)
	-$(TRAIN) -m +experiment=converged_fetch_reach_evaluation hydra.sweeper.params.seed=5 'ensemble.settings=[standard]' torch_threads=1 $(LAUNCH)
	-$(TRAIN) -m +experiment=converged_fetch_reach_adaptation $(LAUNCH)
	bash $(RECIPE)/publish.sh adapt
	@echo "Reports: $(RECIPE)/adaptation_report/{lock,lock_at_zero}/report.md"
study-fetch-reach: study-fetch-reach-explain study-fetch-reach-evaluate study-fetch-reach-faithfulness study-fetch-reach-report

# The Walker2d study (docs/results/walker2d_recipe/): MLP agents that walk, explained and seen
# walking (the explanation phase), and the paper's 14 settings on 200-step episodes (the
# evaluation phase, in two halves by seed); each phase commits its outputs there.
WALKER := docs/results/walker2d_recipe
study-walker2d-explain: $(STAMP)     # 3 MLP 256-256 seeds x 300k frames in one pack (~3.5 h of one core), LRP, video
	-$(TRAIN) -m +experiment=converged_walker2d_explanation $(LAUNCH)
	bash $(WALKER)/publish.sh explain
study-walker2d-gn: $(STAMP)         # 3 GN 64/32 seeds x 35k frames in one pack on 2 threads (~51 min), LRP
	-$(TRAIN) -m +experiment=walker2d_gn_explanation $(LAUNCH)
	bash $(WALKER)/publish.sh gn
study-walker2d-gn-walk: $(STAMP)    # GN-SAC that walks: the screen's best variant, 3 seeds x 300k frames (resumes; hours a seed)
	-$(TRAIN) -m +experiment=walker2d_gn_walk $(LAUNCH)
	bash docs/results/walker2d_gn_walk/publish.sh curve
	bash docs/results/walker2d_gn_walk/publish.sh ship
study-walker2d-evaluate-a: $(STAMP)  # 14 settings x seeds 0-2 x 100k frames of MLP 64-64, 3 packs
	-$(TRAIN) -m +experiment=converged_walker2d_evaluation hydra.sweeper.params.seed=0 ensemble.size=3 $(LAUNCH)
	bash $(WALKER)/publish.sh evaluate
study-walker2d-evaluate-b: $(STAMP)  # the same, seeds 3-4
	-$(TRAIN) -m +experiment=converged_walker2d_evaluation hydra.sweeper.params.seed=3 ensemble.size=2 $(LAUNCH)
	bash $(WALKER)/publish.sh evaluate
study-walker2d-evaluate-c: $(STAMP)  # the same, seeds 5-7 (3 packs, ~1 h 30 min on 2 cores)
	-$(TRAIN) -m +experiment=converged_walker2d_evaluation hydra.sweeper.params.seed=5 ensemble.size=3 $(LAUNCH)
	bash $(WALKER)/publish.sh evaluate
study-walker2d-evaluate-d: $(STAMP)  # the same, seeds 8-9 (3 packs, ~1 h 30 min on 2 cores)
	-$(TRAIN) -m +experiment=converged_walker2d_evaluation hydra.sweeper.params.seed=8 ensemble.size=2 $(LAUNCH)
	bash $(WALKER)/publish.sh evaluate
# the way to the paper's 30 seeds: seeds 10-29 in 12 jobs (4 seed packs of 5 x 3 setting packs), ~16
# core-hours at the measured pack rate: meant for a cluster, e.g. make study-walker2d-evaluate-30 LAUNCHER=slurm
study-walker2d-evaluate-30: $(STAMP)
	-$(TRAIN) -m +experiment=converged_walker2d_evaluation 'hydra.sweeper.params.seed="range(10,30,5)"' ensemble.size=5 $(LAUNCH)
	bash $(WALKER)/publish.sh evaluate
study-walker2d-faithfulness: $(STAMP)  # test-time faithfulness of the explained agents (no training)
	bash $(WALKER)/publish.sh faithfulness
study-walker2d-report: $(STAMP)      # the report of the committed runs and relevance (seconds)
	bash $(WALKER)/publish.sh report
	@echo "Report: $(WALKER)/report/report.md"

# The first FetchReach study at laptop scale (#12, docs/results/fetch_reach_laptop/: agents that
# do not yet reach): about 2 hours on 2 cores.
STUDY := multirun/study_fetch_reach
study-fetch-reach-laptop: $(STAMP)
	-$(TRAIN) -m +experiment=study_fetch_reach_explanation $(LAUNCH)
	$(EXPLAIN) runs=[multirun/study_fetch_reach_explanation] episodes=20
	-$(TRAIN) -m +experiment=study_fetch_reach_evaluation $(LAUNCH)
	$(REPORT) sweeps=[multirun/study_fetch_reach_evaluation] relevance=multirun/study_fetch_reach_explanation/explain/relevance.json out=$(STUDY)_report
	@echo "Report: $(STUDY)_report/report.md (figures beside it)"

# The paper's experiments at full scale (days on a CPU: use LAUNCHER=slurm on a cluster).
paper-walker2d: $(STAMP)
	-$(TRAIN) -m +experiment=walker2d_explanation $(LAUNCH)
	$(EXPLAIN) runs=[multirun/walker2d_explanation] episodes=20
	-$(TRAIN) -m +experiment=walker2d_evaluation $(LAUNCH)
	$(REPORT) sweeps=[multirun/walker2d_evaluation] relevance=multirun/walker2d_explanation/explain/relevance.json

paper-fetch-reach: $(STAMP)
	-$(TRAIN) -m +experiment=fetch_reach_explanation $(LAUNCH)
	$(EXPLAIN) runs=[multirun/fetch_reach_explanation] episodes=20
	-$(TRAIN) -m +experiment=fetch_reach_evaluation $(LAUNCH)
	$(REPORT) sweeps=[multirun/fetch_reach_evaluation] relevance=multirun/fetch_reach_explanation/explain/relevance.json

# Fault adaptation: the explanation-phase agents (reused when done), explained, then each joint
# broken and adapted, against the same fault from scratch; the adaptation report.
adaptation-demo: $(STAMP)
	$(TRAIN) -m +experiment=demo_explanation $(LAUNCH)
	$(EXPLAIN) runs=[multirun/demo_explanation] episodes=5
	-$(TRAIN) -m +experiment=demo_adaptation $(LAUNCH)
	$(REPORT) sweeps=[multirun/demo_adaptation] relevance=multirun/demo_explanation/explain/relevance.json out=multirun/demo_adaptation_report
	@echo "Report: multirun/demo_adaptation_report/report.md (figures beside it)"

adaptation-fetch-reach: $(STAMP)
	-$(TRAIN) -m +experiment=fetch_reach_explanation $(LAUNCH)
	$(EXPLAIN) runs=[multirun/fetch_reach_explanation] episodes=20
	-$(TRAIN) -m +experiment=fetch_reach_adaptation $(LAUNCH)
	$(REPORT) sweeps=[multirun/fetch_reach_adaptation] relevance=multirun/fetch_reach_explanation/explain/relevance.json

adaptation-walker2d: $(STAMP)
	-$(TRAIN) -m +experiment=walker2d_explanation $(LAUNCH)
	$(EXPLAIN) runs=[multirun/walker2d_explanation] episodes=20
	-$(TRAIN) -m +experiment=walker2d_adaptation $(LAUNCH)
	$(REPORT) sweeps=[multirun/walker2d_adaptation] relevance=multirun/walker2d_explanation/explain/relevance.json

# make video RUN=<run dir> [ACTION=all|<action>]: one episode, each entity coloured by its relevance
video: $(STAMP) gl
	@test -n "$(RUN)" || { echo "usage: make video RUN=<run directory> [ACTION=all|<action>]"; exit 2; }
	$(VIDEO) run=$(RUN) $(if $(ACTION),action=$(ACTION))

# make report SWEEP=multirun/x [RELEVANCE=multirun/y/explain/relevance.json]
report: $(STAMP)
	@test -n "$(SWEEP)" || { echo "usage: make report SWEEP=multirun/<sweep> [RELEVANCE=.../relevance.json]"; exit 2; }
	$(REPORT) sweeps=[$(SWEEP)] $(if $(RELEVANCE),relevance=$(RELEVANCE))

lint: $(STAMP)
	$(PY) -m ruff check lrprl tests bench
	$(PY) -m ruff format --check lrprl tests bench

bench: $(STAMP)
	$(PY) bench/train_speed.py --json bench/results/train_speed.json
	$(PY) bench/train_speed.py --profile
	$(PY) bench/train_throughput.py
	$(PY) bench/lrp_throughput.py
	$(PY) bench/ensemble_throughput.py --sizes 1 8 32 --nets mlp64 mlp --updates 10 --repeats 3
	$(PY) bench/ensemble_throughput.py --sizes 1 8 --nets gn --updates 5 --repeats 3
	$(PY) bench/ensemble_throughput.py --loop --sizes 1 8 32 --nets mlp64 mlp --frames 1200
	$(PY) bench/ensemble_throughput.py --loop --sizes 1 --nets gn --frames 240
	$(PY) bench/ensemble_throughput.py --loop --sizes 32 --nets mlp64 mlp --frames 1200 --precision bf16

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
	rm -rf $(VENV) $(SB3) $(T211) $(TWIN) gpu-bundle* bench/results outputs runs .pytest_cache .ruff_cache *.egg-info
	find multirun -mindepth 1 -maxdepth 1 ! -name README.md -exec rm -rf {} +
	find . -name __pycache__ -type d -prune -exec rm -rf {} +
