# zpt-kit: two commands set everything up on a fresh machine.
#   make reproduce   data, checkpoints, tables (PRESET=fast by default, PRESET=full for paper scale)
#   make test        lint (ruff), unit tests, every notebook under nbval
#   make test-fast   lint (ruff), the unit tests not marked slow (no notebooks)
#   make train       re-train every checkpoint in dependency order (hours; never run by CI or reproduce)
#   make data        one dataset (SET=motions) or all of them, PRESET=fast|full, WORKERS=N processes
#   make lab         JupyterLab on the notebooks
PRESET ?= fast
export ZPT_PRESET := $(PRESET)
PY := .venv/bin/python
STAMP := .venv/.installed

SET ?= all
WORKERS ?= 1

.PHONY: reproduce test test-fast train lab venv data clean-data creature-assets

venv: $(STAMP)

# The venv is rebuilt whenever the pins change. torch is pinned to the CPU wheel on disk.
$(STAMP): requirements.txt pyproject.toml
	test -x $(PY) || python3 -m venv .venv
	$(PY) -m pip install -q --upgrade pip
	$(PY) -m pip install -q -r requirements.txt
	$(PY) -m pip install -q --no-deps -e .
	$(PY) -m ipykernel install --sys-prefix --name python3 >/dev/null
	touch $(STAMP)

# One dataset (or all): make data SET=motions PRESET=full [WORKERS=2]
data: $(STAMP)
	$(PY) -m data_gen.build $(SET) --preset $(PRESET) --workers $(WORKERS)

reproduce: $(STAMP)
	$(PY) -m data_gen.build all --preset $(PRESET)
	$(PY) -m zptlib.evaluation.reproduce --preset $(PRESET)

test: $(STAMP)
	$(PY) -m ruff check .
	$(PY) -m ruff format --check .
	$(PY) -m pytest -q tests
	$(PY) -m pytest -q --nbval-lax --nbval-cell-timeout=900 notebooks

# The tests not marked `slow` (pyproject.toml), no notebooks: a few minutes on one core.
test-fast: $(STAMP)
	$(PY) -m ruff check .
	$(PY) -m ruff format --check .
	$(PY) -m pytest -q -m "not slow" tests

# Every checkpoint's re-train command of checkpoints/README.md, in the order they depend on each other:
# pose prior, shape modules (+ part heads), human pose modules, the quadruped ones. Each reads the
# datasets its section lists, built first. The committed checkpoints are the full preset's, so this trains
# at TRAIN_PRESET=full unless told otherwise (it overwrites checkpoints/). Hours; never run by CI or reproduce.
TRAIN_PRESET ?= full
train: $(STAMP)
	$(PY) -m data_gen.build all --preset $(TRAIN_PRESET)
	$(PY) -m zptlib.train.train_pose_prior --preset $(TRAIN_PRESET)
	$(PY) -m zptlib.train.train_shape --preset $(TRAIN_PRESET) --steps 7000 --max-minutes 140 --train-sets humans stylized-train --part-supervision all --out checkpoints/shape.pt
	$(PY) -m zptlib.train.train_parts --preset $(TRAIN_PRESET)
	$(PY) -m zptlib.train.train_shape --preset $(TRAIN_PRESET) --steps 7000 --max-minutes 140 --train-sets humans stylized-train --part-supervision all --no-inverse --out checkpoints/shape_wo_inv.pt
	$(PY) -m zptlib.train.train_parts --preset $(TRAIN_PRESET) --from checkpoints/shape_wo_inv.pt
	$(PY) -m zptlib.train.train_shape --preset $(TRAIN_PRESET) --steps 7000 --max-minutes 140 --train-sets humans stylized-train --part-supervision humans --threads 1 --out checkpoints/shape_humans_parts.pt
	$(PY) -m zptlib.train.train_pose --preset $(TRAIN_PRESET) --steps 7000 --pose-characters all --transforms joints --weight-supervision 0.1 --residual-penalty 1.0 --threads 1 --out checkpoints/pose_transforms.pt
	$(PY) -m zptlib.train.train_joints --preset $(TRAIN_PRESET) --weight-steps 1500 --out checkpoints/pose_kinematic.pt
	$(PY) -m zptlib.train.train_pose --preset $(TRAIN_PRESET) --steps 9000 --pose-characters humans --out checkpoints/pose_transforms_humans.pt
	$(PY) -m zptlib.train.train_pose --preset $(TRAIN_PRESET) --steps 7000 --pose-characters all --transforms joints --weight-supervision 0.1 --residual-penalty 1.0 --shape-checkpoint checkpoints/shape_wo_inv.pt --out checkpoints/pose_transforms_wo_inv.pt
	$(PY) -m zptlib.train.train_joints --preset $(TRAIN_PRESET) --weight-steps 1500 --from checkpoints/pose_transforms_wo_inv.pt --out checkpoints/pose_kinematic_wo_inv.pt
	$(PY) -m zptlib.train.train_pose --preset $(TRAIN_PRESET) --steps 7000 --pose-characters all --part-source labels --no-residual --out checkpoints/part_level.pt
	$(PY) -m data_gen.quadrupeds --avatar data/average_quadruped.npz
	$(PY) -m data_gen.quadruped_motions --train-poses data/quadruped_train_gaits.npz
	$(PY) -m zptlib.train.train_pose_prior --preset $(TRAIN_PRESET) --skeleton quadruped --avatar data/average_quadruped.npz --extra-poses data/quadruped_train_gaits.npz --out checkpoints/pose_prior_quadruped.pt --threads 1
	$(PY) -m zptlib.train.train_shape --preset $(TRAIN_PRESET) --train-sets quadrupeds quadruped-stylized --out checkpoints/shape_quadruped_stylized.pt --max-minutes 45 --threads 1
	$(PY) -m zptlib.train.train_pose --preset $(TRAIN_PRESET) --skeleton quadruped --pose-characters quadrupeds-all --shape-checkpoint checkpoints/shape_quadruped_stylized.pt --steps 6500 --max-minutes 55 --threads 1 --no-progress --out checkpoints/pose_deform_quadruped_stylized.pt
	$(PY) -m zptlib.train.train_pose --preset $(TRAIN_PRESET) --skeleton quadruped --pose-characters quadrupeds-all --shape-checkpoint checkpoints/shape_quadruped_stylized.pt --steps 6500 --max-minutes 55 --transforms joints --weight-supervision 0.1 --residual-penalty 1.0 --threads 1 --no-progress --out checkpoints/pose_transforms_quadruped.pt
	$(PY) -m zptlib.train.train_joints --preset $(TRAIN_PRESET) --from checkpoints/pose_transforms_quadruped.pt --weight-steps 1500 --regressor-sets --ridge 1e-2 --out checkpoints/pose_kinematic_quadruped.pt
	$(PY) -m zptlib.train.train_pose --preset $(TRAIN_PRESET) --skeleton quadruped --pose-characters quadrupeds-all --shape-checkpoint checkpoints/shape_quadruped_stylized.pt --steps 4000 --part-source labels --no-residual --transforms parts --out checkpoints/part_level_quadruped_stylized.pt --max-minutes 25 --threads 1 --no-progress
	$(MAKE) creature-assets
	$(PY) -m zptlib.train.train_pose_prior --preset $(TRAIN_PRESET) --skeleton creature --avatar zptlib/data/average_creature.npz --extra-poses data/creature_train_gaits.npz --out checkpoints/pose_prior_creature.pt --threads 1
	$(PY) -m zptlib.train.train_shape --preset $(TRAIN_PRESET) --skeleton creature --out checkpoints/shape_creature.pt --max-minutes 50 --threads 1
	$(PY) -m zptlib.train.train_pose --preset $(TRAIN_PRESET) --skeleton creature --steps 6500 --max-minutes 40 --transforms joints --weight-supervision 0.1 --residual-penalty 1.0 --threads 1 --no-progress --out checkpoints/pose_transforms_creature.pt
	$(PY) -m zptlib.train.train_joints --preset $(TRAIN_PRESET) --from checkpoints/pose_transforms_creature.pt --weight-steps 1500 --regressor-sets --ridge 1e-2 --out checkpoints/pose_kinematic_creature.pt
	$(PY) -m zptlib.train.train_pose --preset $(TRAIN_PRESET) --skeleton creature --steps 4000 --part-source labels --no-residual --transforms parts --out checkpoints/part_level_creature.pt --max-minutes 25 --threads 1 --no-progress

# The creature generators' committed files (zptlib/data/, issue (W)) and the training poses (data/).
creature-assets: $(STAMP)
	$(PY) -m data_gen.creatures --avatar zptlib/data/average_creature.npz
	$(PY) -m data_gen.creature_motions --test-poses zptlib/data/creature_test_poses.npz --train-poses data/creature_train_gaits.npz

# JupyterLab on the notebooks. Plain `make lab` serves on localhost and opens a browser; for a remote
# machine (docs/remote_lab.md): `make lab PORT=8888` (an ssh tunnel: no browser, fail if the port is
# taken rather than silently take the next one), `make lab HOST=0.0.0.0 PORT=8888` (a container's
# published port), LAB_ARGS='--allow-root' for more jupyter lab options. HOST and PORT count only on
# make's command line: tcsh exports HOST (the machine's name) and many hosts export PORT.
LAB_HOST = $(if $(filter command line,$(origin HOST)),$(HOST))
LAB_PORT = $(if $(filter command line,$(origin PORT)),$(PORT))
lab: $(STAMP)
	.venv/bin/jupyter lab notebooks $(if $(LAB_HOST),--ip=$(LAB_HOST)) \
		$(if $(LAB_PORT),--port=$(LAB_PORT) --ServerApp.port_retries=0) \
		$(if $(LAB_HOST)$(LAB_PORT),--no-browser) $(LAB_ARGS)

clean-data:
	rm -rf data
