# The paper's experiment grid: env x setting x method x seed, as file targets.
#
#   make -f examples/Makefile                                   # everything, paper budgets, 3 seeds
#   make -f examples/Makefile PRESET=fast ENVS=Hopper -j2        # one env at the fast preset, 2 jobs
#   make -f examples/Makefile runs/paper/Hopper/ppo-low/MOOD-CRL/seed0.pt   # one cell, one seed
#   make -f examples/Makefile report                            # the figure and table from what exists
#   make -f examples/Makefile grid-ood                          # the grid OOD experiment (CNF against MLP)
#   make -f examples/Makefile archive                           # logs without data/checkpoints -> results/
#   make -f examples/Makefile ENVS=Hopper pack                  # an unfinished grid, to go on elsewhere:
#   make -f examples/Makefile ENVS=Hopper unpack                #   checkpoints and resume states, no data
#
# Stages shared by several runs (data, splits, flows, worlds) are built once; independent runs go side
# by side with -j (each process gets one torch thread); a rerun skips finished artifacts and the
# training stages continue an interrupted run with --resume.
#
# Presets (docs/results.md states what each costs):
#   paper: collect 3000 episodes; flow 2000 epochs; mapper / MLP 1000 epochs; MOPO <= 1000 (early stop);
#          REINFORCE 5000 and PPO 3000 training episodes; OptiDICE 3000 episodes of 10 gradient steps.
#   fast:  the same data, each split subsampled to at most 100,000 transitions (only HalfCheetah's and
#          Walker2d's can be larger: HalfCheetah's low set is 2,000,000); flow 100, mapper / MLP 50,
#          MOPO <= 50 epochs; REINFORCE 1000, PPO 1500 episodes (at 600, Online PPO had not learned
#          InvertedPendulum: 39); OptiDICE 600 episodes.

PRESET ?= paper
ROOT ?= runs/$(PRESET)
ENVS ?= InvertedPendulum Hopper Walker2d HalfCheetah
SEEDS ?= 0 1 2
MOOD ?= .venv/bin/mood --threads 1
SETTINGS := reinforce-low ppo-low ppo-medium
MODEL_METHODS := MOOD-CRL MOOD-RL MOPO MLP

ifeq ($(PRESET),paper)
FLOW_EPOCHS ?= 2000
MAPPER_EPOCHS ?= 1000
REINFORCE_EPISODES ?= 5000
PPO_EPISODES ?= 3000
OPTIDICE_EPISODES ?= 3000
MAX_ROWS ?=
else ifeq ($(PRESET),fast)
FLOW_EPOCHS ?= 100
MAPPER_EPOCHS ?= 50
REINFORCE_EPISODES ?= 1000
PPO_EPISODES ?= 1500
OPTIDICE_EPISODES ?= 600
MAX_ROWS ?= 100000
else
$(error PRESET must be paper or fast)
endif

graph_InvertedPendulum := graphs/inverted_pendulum.yaml
graph_Hopper := graphs/hopper.yaml
graph_Walker2d := graphs/walker.yaml
graph_HalfCheetah := graphs/halfcheetah.yaml
episodes_reinforce := $(REINFORCE_EPISODES)
episodes_ppo := $(PPO_EPISODES)
other_low := medium
other_medium := low
world_MOOD-CRL := crl
world_MOOD-RL := rl
world_MOPO := mopo
world_MLP := mlp

.PHONY: all report grid-ood archive pack unpack
.DEFAULT_GOAL := all
.DELETE_ON_ERROR:
.SECONDARY:

# --- per env: data, splits, flows, worlds ---------------------------------------------------------------------
define ENV_RULES
$(ROOT)/$(1)/data.h5:
	$(MOOD) collect --env $(1)-v5 --episodes 3000 --seed 0 -q -o $$@
$(ROOT)/$(1)/low.h5: $(ROOT)/$(1)/data.h5
	$(MOOD) split $$< --quality low $(if $(MAX_ROWS),--max-rows $(MAX_ROWS)) --seed 0 -o $$@
$(ROOT)/$(1)/medium.h5: $(ROOT)/$(1)/data.h5
	$(MOOD) split $$< --quality medium $(if $(MAX_ROWS),--max-rows $(MAX_ROWS)) --seed 0 -o $$@
$(ROOT)/$(1)/models/flow-crl-%.pt: $(ROOT)/$(1)/%.h5
	$(MOOD) fit-flow $$< --graph $(graph_$(1)) --epochs $(FLOW_EPOCHS) --resume -q -o $$@
$(ROOT)/$(1)/models/flow-rl-%.pt: $(ROOT)/$(1)/%.h5
	$(MOOD) fit-flow $$< --no-graph --epochs $(FLOW_EPOCHS) --resume -q -o $$@
$(ROOT)/$(1)/models/world-crl-%.pt: $(ROOT)/$(1)/%.h5 $(ROOT)/$(1)/models/flow-crl-%.pt $(ROOT)/$(1)/low.h5 $(ROOT)/$(1)/medium.h5
	$(MOOD) fit-mapper $$< --flow $$(word 2,$$^) --epochs $(MAPPER_EPOCHS) --test $(ROOT)/$(1)/$$(other_$$*).h5 --resume -q -o $$@
$(ROOT)/$(1)/models/world-rl-%.pt: $(ROOT)/$(1)/%.h5 $(ROOT)/$(1)/models/flow-rl-%.pt $(ROOT)/$(1)/low.h5 $(ROOT)/$(1)/medium.h5
	$(MOOD) fit-mapper $$< --flow $$(word 2,$$^) --epochs $(MAPPER_EPOCHS) --test $(ROOT)/$(1)/$$(other_$$*).h5 --resume -q -o $$@
$(ROOT)/$(1)/models/world-mlp-%.pt: $(ROOT)/$(1)/%.h5 $(ROOT)/$(1)/low.h5 $(ROOT)/$(1)/medium.h5
	$(MOOD) fit-mapper $$< --kind mlp --epochs $(MAPPER_EPOCHS) --test $(ROOT)/$(1)/$$(other_$$*).h5 --resume -q -o $$@
$(ROOT)/$(1)/models/world-mopo-%.pt: $(ROOT)/$(1)/%.h5 $(ROOT)/$(1)/low.h5 $(ROOT)/$(1)/medium.h5
	$(MOOD) fit-mapper $$< --kind mopo --epochs $(MAPPER_EPOCHS) --test $(ROOT)/$(1)/$$(other_$$*).h5 --resume -q -o $$@
endef

# --- per env, setting, method, seed: one policy run -----------------------------------------------------------
# $(1) env, $(2) algo, $(3) quality, $(4) method, $(5) seed
define MODEL_RUN
$(ROOT)/$(1)/$(2)-$(3)/$(4)/seed$(5).pt: $(ROOT)/$(1)/models/world-$(world_$(4))-$(3).pt
	$(MOOD) train-policy --world $$< --algo $(2) --episodes $(episodes_$(2)) --seed $(5) --setting $(2)-$(3) --resume -q -o $$@
ALL_RUNS += $(ROOT)/$(1)/$(2)-$(3)/$(4)/seed$(5).pt
endef

define ONLINE_RUN
$(ROOT)/$(1)/online-$(2)/seed$(3).pt:
	$(MOOD) train-policy --env $(1)-v5 --algo $(2) --episodes $(episodes_$(2)) --seed $(3) --setting online-$(2) --resume -q -o $$@
ALL_RUNS += $(ROOT)/$(1)/online-$(2)/seed$(3).pt
endef

define OPTIDICE_RUN
$(ROOT)/$(1)/optidice-$(2)/seed$(3).pt: $(ROOT)/$(1)/$(2).h5
	$(MOOD) train-policy --algo optidice --data $$< --episodes $(OPTIDICE_EPISODES) --seed $(3) --setting optidice-$(2) --resume -q -o $$@
ALL_RUNS += $(ROOT)/$(1)/optidice-$(2)/seed$(3).pt
endef

$(foreach e,$(ENVS),$(eval $(call ENV_RULES,$(e))))
$(foreach e,$(ENVS),$(foreach s,$(SEEDS),$(foreach m,$(MODEL_METHODS),\
  $(eval $(call MODEL_RUN,$(e),reinforce,low,$(m),$(s)))\
  $(eval $(call MODEL_RUN,$(e),ppo,low,$(m),$(s)))\
  $(eval $(call MODEL_RUN,$(e),ppo,medium,$(m),$(s))))))
$(foreach e,$(ENVS),$(foreach s,$(SEEDS),$(foreach a,reinforce ppo,$(eval $(call ONLINE_RUN,$(e),$(a),$(s))))))
$(foreach e,$(ENVS),$(foreach s,$(SEEDS),$(foreach q,low medium,$(eval $(call OPTIDICE_RUN,$(e),$(q),$(s))))))

all: $(ALL_RUNS)
	$(MOOD) report --grid $(ROOT) -o $(ROOT)/report

report:
	$(MOOD) report --grid $(ROOT) -o $(ROOT)/report

# Finished stages' logs and the splits' top-10% returns, small enough to commit; `mood report --grid
# $(ARCHIVE)` draws the same figure and table from them (scripts/archive_runs.py).
PYTHON ?= .venv/bin/python
ARCHIVE ?= results/$(PRESET)
archive:
	$(PYTHON) scripts/archive_runs.py $(ROOT) $(ARCHIVE)

# An unfinished grid carried to another machine or a later day (scripts/carry_runs.py): `pack` copies the
# ENVS' checkpoints, resume states and logs, not their data sets; `unpack`, in a fresh clone, regenerates
# the data sets (byte for byte the same) and puts the rest back, so the grid continues where it stopped.
PACK ?= results/$(PRESET)-pack
pack:
	$(PYTHON) scripts/carry_runs.py pack $(ROOT) $(PACK) $(ENVS)
unpack: $(foreach e,$(ENVS),$(ROOT)/$(e)/low.h5 $(ROOT)/$(e)/medium.h5)
	$(PYTHON) scripts/carry_runs.py unpack $(PACK) $(ROOT)

# --- the grid OOD experiment (docs/grid_experiment.md) ------------------------------------------------------
# Every (free cell, move) pair of the 15x15 grid; CNF and MLP worlds fit on the states s >= 45 and scored on
# all of them. One seed (0), the paper's budgets on either preset: about 5 minutes on one thread.
GRID_ROOT ?= runs/grid-ood
GRID_FLOW_EPOCHS ?= 2000
GRID_MAPPER_EPOCHS ?= 1000

grid-ood: $(GRID_ROOT)/report/grid_errors.md

$(GRID_ROOT)/all.h5:
	$(MOOD) collect --env mood/Grid15x15-v0 --exhaustive --seed 0 -q -o $@
$(GRID_ROOT)/seen.h5: $(GRID_ROOT)/all.h5
	$(MOOD) split $< --states 45:225 -o $@
$(GRID_ROOT)/unseen.h5: $(GRID_ROOT)/all.h5
	$(MOOD) split $< --states 0:45 -o $@
$(GRID_ROOT)/flow.pt: $(GRID_ROOT)/seen.h5
	$(MOOD) fit-flow $< --graph graphs/grid.yaml --epochs $(GRID_FLOW_EPOCHS) --batch-size 64 --resume -q -o $@
$(GRID_ROOT)/cnf.pt: $(GRID_ROOT)/seen.h5 $(GRID_ROOT)/flow.pt $(GRID_ROOT)/unseen.h5
	$(MOOD) fit-mapper $< --flow $(word 2,$^) --epochs $(GRID_MAPPER_EPOCHS) --test $(word 3,$^) --resume -q -o $@
$(GRID_ROOT)/mlp.pt: $(GRID_ROOT)/seen.h5 $(GRID_ROOT)/unseen.h5
	$(MOOD) fit-mapper $< --kind mlp --epochs $(GRID_MAPPER_EPOCHS) --test $(word 2,$^) --resume -q -o $@
$(GRID_ROOT)/report/grid_errors.md: $(GRID_ROOT)/cnf.pt $(GRID_ROOT)/mlp.pt $(GRID_ROOT)/all.h5
	$(MOOD) grid-errors --world CNF=$(word 1,$^) --world MLP=$(word 2,$^) --data $(word 3,$^) -o $(GRID_ROOT)/report
