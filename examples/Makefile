# One env, one method, one replicate: the pipeline's stages chained as file targets,
#   data -> splits -> flow -> world -> policy -> evaluate
# (the paper's whole grid of envs, settings, methods and replicates is the Snakemake workflow, workflow/Snakefile:
# docs/workflow.md).
#
#   make -f examples/Makefile -j2            # MOOD-CRL on InvertedPendulum, reinforce-low, replicate 0, paper budgets
#   make -f examples/Makefile ENV=Hopper SETTING=ppo-medium METHOD=MLP REPLICATE=1 PRESET=fast -j2
#   make -f examples/Makefile POLICY_SEEDS=0,1,2 PRESET=fast   # three policies in replicate 0's world, one process
#   make -f examples/Makefile grid-ood       # the grid OOD experiment (CNF against MLP and MLP-next)
#
# Replicate R (REPLICATE=R; SEED=R is the same) is the workflow's: its own data set (collect --seed R), splits,
# flow, world and policy, every stage with --seed R, in ROOT/ENV/rR/ (ROOT = runs/PRESET), where the workflow
# puts them, so the two share finished stages and `mood report --grid ROOT` reads either. The budgets and
# method options are the preset's in workflow/config.yaml (its `preset` unless PRESET is given), and any of
# them can be set here too: FLOW_EPOCHS=500. A rerun skips finished artifacts; the training stages continue an
# interrupted run with --resume.
#
# POLICY_SEEDS (default: R) are the seeds of the policies trained in the replicate's world: with several
# (POLICY_SEEDS=0,1,2), one `train-policy --seeds` process trains them all, their episodes sharing each world
# step, and writes each seed's seedK.pt and run folder as a `--seed K` run would (docs/design.md, "Several seeds
# in one process"). Their spread is the policy's variance in one world; the replicates' is data, models and policy.

CONFIG ?= workflow/config.yaml
PYTHON ?= .venv/bin/python
MOOD ?= .venv/bin/mood --threads 1
ENV ?= InvertedPendulum
SETTING ?= reinforce-low
METHOD ?= MOOD-CRL
REPLICATE ?= $(if $(SEED),$(SEED),0)

# From $(CONFIG): PRESET (its `preset`), that preset's budgets and options as COLLECT_EPISODES, LOW_EPISODES,
# ..., EVAL_EPISODES, FLOW_TARGET, OOD_CUT, ... (a null is left unset), and the env's ENV_ID and GRAPH; a value
# given on the command line or in the environment wins.
CONFIG_VARS := $(shell $(PYTHON) -c 'import sys, yaml; c = yaml.safe_load(open(sys.argv[1])); \
  p = sys.argv[2] or c["preset"]; e = c["env_specs"][sys.argv[3]]; \
  v = dict(PRESET=p, ENV_ID=e["id"], GRAPH=e["graph"], **{k.upper(): x for k, x in c["presets"][p].items()}); \
  print(*(f"{k}={x}" for k, x in v.items() if x is not None))' $(CONFIG) '$(PRESET)' '$(ENV)' 2>/dev/null)
ifeq ($(CONFIG_VARS),)
$(error cannot read PRESET '$(PRESET)' and ENV '$(ENV)' from $(CONFIG): name a preset of its `presets` and an env \
  of its `env_specs`, and give a PYTHON with pyyaml (PYTHON=$(PYTHON)))
endif
$(foreach kv,$(CONFIG_VARS),$(eval $(subst =, ?= ,$(kv))))

world_MOOD-CRL := crl
world_MOOD-RL := rl
world_MOPO := mopo
world_MLP := $(if $(filter next,$(MLP_TARGET)),mlp-next,mlp)
WORLD := $(world_$(METHOD))
ifeq ($(WORLD),)
$(error METHOD must be MOOD-CRL, MOOD-RL, MOPO or MLP; Online and OptiDICE runs are in workflow/Snakefile)
endif
ALGO := $(word 1,$(subst -, ,$(SETTING)))
QUALITY := $(word 2,$(subst -, ,$(SETTING)))
ifeq ($(filter reinforce-low reinforce-medium ppo-low ppo-medium,$(SETTING)),)
$(error SETTING must be ALGO-QUALITY with ALGO reinforce or ppo and QUALITY low or medium, e.g. ppo-low)
endif
OTHER := $(if $(filter low,$(QUALITY)),medium,low)
EPISODES := $(if $(filter ppo,$(ALGO)),$(PPO_EPISODES),$(REINFORCE_EPISODES))
ROOT ?= runs/$(PRESET)
ifeq ($(shell echo '$(REPLICATE)' | grep -xE '[0-9]+'),)
$(error REPLICATE must be a whole number >= 0, e.g. REPLICATE=1)
endif
R := $(REPLICATE)
E := $(ROOT)/$(ENV)/r$(R)
comma := ,
empty :=
space := $(empty) $(empty)
POLICY_SEEDS ?= $(R)
PSEEDS := $(subst $(comma), ,$(POLICY_SEEDS))
ifneq ($(shell echo '$(PSEEDS)' | grep -xE '[0-9]+( [0-9]+)*'),$(strip $(PSEEDS)))
$(error POLICY_SEEDS must be whole numbers >= 0 separated by commas, e.g. POLICY_SEEDS=0,1,2)
endif
POLICIES := $(foreach s,$(PSEEDS),$(E)/$(SETTING)/$(METHOD)/seed$(s).pt)
POLICY := $(firstword $(POLICIES))
# one seed: --seed K -o its file; several: --seeds K,L,... -o the folder's .pt, which writes each seedK.pt in it
SEED_ARGS := $(if $(word 2,$(PSEEDS)),--seeds $(subst $(space),$(comma),$(strip $(PSEEDS))) -o $(E)/$(SETTING)/$(METHOD).pt,--seed $(PSEEDS) -o $(POLICY))
# the flow worlds' score compared with c (the other worlds have no density to score)
OOD := --ood-cut $(OOD_CUT)$(if $(filter crl rl,$(WORLD)), --ood-score $(OOD_SCORE))
# --quality low / medium, or the preset's episode range; at most MAX_ROWS transitions
split_args = $(if $($(1)_EPISODES),--episodes $($(1)_EPISODES),--quality $(2)) $(if $(MAX_ROWS),--max-rows $(MAX_ROWS))

.PHONY: all grid-ood
.DEFAULT_GOAL := all
.DELETE_ON_ERROR:
.SECONDARY:

all: $(POLICIES:.pt=.eval.json)

$(E)/data.h5:
	$(MOOD) collect --env $(ENV_ID) --episodes $(COLLECT_EPISODES) --seed $(R) -q -o $@
$(E)/low.h5: $(E)/data.h5
	$(MOOD) split $< $(call split_args,LOW,low) --seed $(R) -o $@
$(E)/medium.h5: $(E)/data.h5
	$(MOOD) split $< $(call split_args,MEDIUM,medium) --seed $(R) -o $@
$(E)/models/flow-crl-%.pt: $(E)/%.h5
	$(MOOD) fit-flow $< --graph $(GRAPH) --target $(FLOW_TARGET) --epochs $(FLOW_EPOCHS) --seed $(R) --resume -q -o $@
$(E)/models/flow-rl-%.pt: $(E)/%.h5
	$(MOOD) fit-flow $< --no-graph --target $(FLOW_TARGET) --epochs $(FLOW_EPOCHS) --seed $(R) --resume -q -o $@
# fit-mapper's options after the model's: budget, the other split's one-step errors, the replicate's seed
MAPPER_ARGS = --epochs $(MAPPER_EPOCHS) --test $(E)/$(OTHER).h5 --seed $(R) --resume -q -o $@
$(E)/models/world-crl-%.pt: $(E)/%.h5 $(E)/models/flow-crl-%.pt $(E)/low.h5 $(E)/medium.h5
	$(MOOD) fit-mapper $< --flow $(word 2,$^) --logp-quantile $(LOGP_QUANTILE) $(MAPPER_ARGS)
$(E)/models/world-rl-%.pt: $(E)/%.h5 $(E)/models/flow-rl-%.pt $(E)/low.h5 $(E)/medium.h5
	$(MOOD) fit-mapper $< --flow $(word 2,$^) --logp-quantile $(LOGP_QUANTILE) $(MAPPER_ARGS)
$(E)/models/world-mlp-next-%.pt: $(E)/%.h5 $(E)/low.h5 $(E)/medium.h5
	$(MOOD) fit-mapper $< --kind mlp --target next $(MAPPER_ARGS)
$(E)/models/world-mlp-%.pt: $(E)/%.h5 $(E)/low.h5 $(E)/medium.h5
	$(MOOD) fit-mapper $< --kind mlp --target delta $(MAPPER_ARGS)
$(E)/models/world-mopo-%.pt: $(E)/%.h5 $(E)/low.h5 $(E)/medium.h5
	$(MOOD) fit-mapper $< --kind mopo --mopo-penalty $(MOPO_PENALTY) $(MAPPER_ARGS)
$(POLICY): $(E)/models/world-$(WORLD)-$(QUALITY).pt
	$(MOOD) train-policy --world $< --algo $(ALGO) --episodes $(EPISODES) --setting $(SETTING) $(OOD) --eval-every $(EVAL_EVERY) --eval-episodes $(EVAL_EPISODES) --step $(WORLD_STEP) --resume -q $(SEED_ARGS)
# the other seeds' policies come from the same process as the first's
$(filter-out $(POLICY),$(POLICIES)): $(POLICY)
	@test -f $@ || { echo "$@ is missing: delete $(POLICY) and rerun make" >&2; exit 2; }
$(POLICIES:.pt=.eval.json): %.eval.json: %.pt
	$(MOOD) evaluate $< --episodes $(EVALUATE_EPISODES) --json $@

# --- the grid OOD experiment (docs/grid_experiment.md) ------------------------------------------------------
# Every (free cell, move) pair of the 15x15 grid; CNF (s' - s), MLP and MLP-next worlds fit on the states s >= 45
# and scored on all of them, by scripts/grid_ood.sh for each of GRID_SEEDS (the seeds of the models; the data
# are shared): GRID_ROOT/seedSEED/report/grid_errors.csv. The paper's budgets on either preset.
GRID_ROOT ?= runs/grid-ood
GRID_SEEDS ?= 0 1 2
GRID_FLOW_EPOCHS ?= 2000
GRID_MAPPER_EPOCHS ?= 1000

grid-ood: $(foreach s,$(GRID_SEEDS),$(GRID_ROOT)/seed$(s)/report/grid_errors.md)

$(GRID_ROOT)/seed%/report/grid_errors.md:
	ROOT=$(GRID_ROOT) GRID_FLOW_EPOCHS=$(GRID_FLOW_EPOCHS) GRID_MAPPER_EPOCHS=$(GRID_MAPPER_EPOCHS) \
	  MOOD="$(MOOD)" bash scripts/grid_ood.sh $*
