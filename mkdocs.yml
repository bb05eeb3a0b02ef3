site_name: hmdp-gym
site_description: >-
  Hierarchical HMDP + MPC decision making for automated lane changes, as a Gymnasium environment
  on highway-env, with the HMDP-MPC planners, a rule-based agent, RL baselines and a benchmark.
docs_dir: docs
site_dir: site
strict: true
exclude_docs: |
  hooks/

theme:
  name: material
  features:
    - navigation.sections
    - navigation.top
    - content.code.copy
    - search.highlight

# Every relative link is checked: a link to a page, an anchor or a file that is not there fails
# the strict build.
validation:
  omitted_files: warn
  absolute_links: warn
  unrecognized_links: warn
  anchors: warn

extra_css:
  - stylesheets/extra.css

markdown_extensions:
  - admonition
  - attr_list
  - md_in_html
  - tables
  - toc:
      permalink: true
  - pymdownx.superfences
  - pymdownx.highlight
  - pymdownx.inlinehilite

hooks:
  - docs/hooks/repo_files.py
  - docs/hooks/config_table.py

watch:
  - hmdp_gym
  - agents
  - results
  - CHANGELOG.md
  - README.md

plugins:
  - search
  - autorefs:
      resolve_closest: true
  - mkdocstrings:
      default_handler: python
      handlers:
        python:
          paths: [.]
          options:
            docstring_style: sphinx
            docstring_options:
              warn_unknown_params: true
              warn_missing_types: false
            extensions:
              - !relative $config_dir/docs/hooks/griffe_roles.py:
                  # Modules being edited elsewhere with known broken references (the manual's
                  # Development page): their roles render as code, unchecked, until fixed.
                  unchecked: []
            scoped_crossrefs: true
            relative_crossrefs: true
            show_root_heading: true
            show_root_full_path: true
            show_source: false
            show_submodules: false
            members_order: source
            heading_level: 2
            merge_init_into_class: true
            show_signature_annotations: true
            signature_crossrefs: false
            show_if_no_docstring: true

# One line per page: a new page is one more line here.
nav:
  - Home: index.md
  - User guide:
      - Getting started: getting-started.md
      - The HMDP: hmdp.md
      - The environment: environment.md
      - Scenarios: scenarios.md
      - Agents: agents.md
      - The idm-mobil peer: agents-idm-mobil.md
      - RL baselines: rl.md
      - The benchmark: benchmark.md
      - Benchmark your own agent: benchmark-your-own-agent.md
      - CommonRoad out, criticality and the score: commonroad-export-and-metrics.md
  - Results and the paper:
      - Results: results.md
      - Performance: performance.md
      - Deviations from the paper: deviations.md
      - Reproducibility: reproducibility.md
  - Internals:
      - Architecture: architecture.md
      - Development: development.md
      - Changelog: ../CHANGELOG.md
  - API reference:
      - Overview: api/index.md
      - hmdp_gym: api/env.md
      - hmdp_gym's world: api/world.md
      - hmdp_gym.scenarios: api/scenarios.md
      - agents: api/agents.md
      - agents.planning: api/planning.md
      - agents.rl: api/rl.md
      - agents.training: api/training.md
      - agents.evaluation: api/evaluation.md
