# The documentation site: `mkdocs build --strict` (scripts/test.sh runs it; `pip install -e ".[docs]"`).
# `mkdocs serve` previews it at http://127.0.0.1:8000. The API pages render the module docstrings with
# mkdocstrings; a broken link, a missing page or an unknown `::: module.name` fails the strict build.
site_name: mood
site_description: Model-based offline RL with causal normalizing flows (MOOD-CRL), a staged command-line tool
docs_dir: docs
site_dir: site
strict: true
exclude_docs: |
  _ext/

theme:
  name: material
  features:
    - navigation.sections
    - navigation.top
    - content.code.copy
    - search.highlight
  palette:
    - scheme: default
      toggle: {icon: material/brightness-7, name: Dark mode}
    - scheme: slate
      toggle: {icon: material/brightness-4, name: Light mode}

validation:
  omitted_files: warn
  absolute_links: warn
  unrecognized_links: warn
  anchors: warn

markdown_extensions:
  - admonition
  - attr_list
  - tables
  - toc:
      permalink: true
  - pymdownx.superfences
  - pymdownx.highlight
  - pymdownx.details
  - pymdownx.snippets:
      base_path: ["."]
      check_paths: true

plugins:
  - search
  - mkdocstrings:
      default_handler: python
      handlers:
        python:
          paths: ["."]
          options:
            extensions:
              - docs/_ext/griffe_option_help.py:OptionHelp
              - docs/_ext/griffe_option_help.py:SphinxRoles
            docstring_style: google
            show_source: false
            show_root_heading: true
            show_root_full_path: false
            show_signature_annotations: true
            separate_signature: true
            members_order: source
            filters: ["!^_"]
            heading_level: 2

nav:
  - Getting started:
      - index.md
      - Options and conventions: usage.md
  - Tutorials:
      - The pipeline on InvertedPendulum: tutorials/pipeline.md
      - Your own env and data: tutorials/own_env.md
      - A world in another RL library: tutorials/rl_libraries.md
      - Counterfactual queries: tutorials/counterfactual_queries.md
      - The grid on a cluster: tutorials/cluster.md
  - Experiments:
      - Results: results.md
      - Model accuracy: model_accuracy.md
      - Counterfactuals: counterfactuals.md
      - Grid experiment: grid_experiment.md
      - Benchmarks: benchmarks.md
  - Design:
      - Design choices: design.md
      - Environments: environments.md
      - Causal graphs: graphs.md
      - Baselines: baselines.md
      - Workflow: workflow.md
  - API:
      - Stages: api/stages.md
      - World models: api/worlds.md
      - Agents: api/agents.md
