site_name: quadswarm-shield
site_description: A PettingZoo env of acceleration-limited vehicles and a decentralized collision-avoidance shield
docs_dir: docs
strict: true

theme:
  name: material
  features:
    - navigation.sections
    - navigation.top
    - content.code.copy

markdown_extensions:
  - admonition
  - attr_list
  - tables
  - toc:
      permalink: true
  - pymdownx.superfences
  - pymdownx.highlight

plugins:
  - search
  - mkdocstrings:
      handlers:
        python:
          paths: [.]
          options:
            docstring_style: google
            docstring_options:
              warn_unknown_params: false
              warn_missing_types: false
            show_submodules: true
            show_source: false
            show_root_heading: true
            heading_level: 2

# Raw outputs kept beside the results pages: served as files, not built as pages.
exclude_docs: |
  *.py
  *.jsonl

validation:
  nav:
    omitted_files: warn
    not_found: warn
  links:
    not_found: warn
    anchors: warn

nav:
  - Home: index.md
  - Guide:
      - Installation: installation.md
      - The environment: environment.md
      - Per-agent infos: infos.md
      - Shield laws: shield-laws.md
      - The robust law: robust-law.md
      - Your own law: user-laws.md
      - Link conditions: link-conditions.md
      - Three dimensions: three-d.md
      - Training: training.md
      - TorchRL: torchrl.md
      - PPO-Lagrangian: lagrangian.md
      - Commands: commands.md
      - CLI reference: cli.md
      - Benchmarks and speed: benchmarks.md
  - API reference:
      - ca_env: api/ca_env.md
      - shield: api/shield.md
      - agents: api/agents.md
      - train: api/train.md
  - Results:
      - Index: results.md
      - Shield validation: validation.md
      - Leaderboard: leaderboard.md
      - Leaderboard, STARMAC-like link: leaderboard-starmac.md
      - Leaderboard, Crazyswarm-like link: leaderboard-crazyswarm.md
      - Link conditions (measured): conditions.md
      - Liveness on a real link: liveness.md
      - Safety envelope: envelope/index.md
      - The robust law's options (log): robust-selection.md
      - The cbf sweep: cbf-sweep.md
      - PPO-Lagrangian runs: lagrangian/report.md
      - "PPO-Lagrangian: the cap sweep's rule": lagrangian/cap_sweep_rule.md
      - "MAPPO: the shape sweep's rule": mappo/shape_sweep_rule.md
      - Comparison, standard: compare/summary.md
      - Comparison, standard, 2026-12-16: compare-2026-12-16/summary.md
      - "Reproducibility: what reproduces": reproducibility.md
      - Comparison, fast PPO shape: compare-fast/summary.md
      - Comparison, STARMAC-like link: compare-starmac/summary.md
      - Comparison, STARMAC-like link, view observations: compare-starmac-view/summary.md
      - Comparison in 3-D: compare-3d/summary.md
      - Comparison, search task: compare-search/summary.md
      - Search study: search/summary.md
      - Swarm scale: swarm/index.md
      - Paper notes: paper-notes.md
  - Changelog: changelog.md
