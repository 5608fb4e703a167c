site_name: quadswarm-shield
docs_dir: docs
theme:
  name: material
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
nav:
  - API:
    - api/ca_env.md
    - api/shield.md
    - api/agents.md
    - api/train.md
