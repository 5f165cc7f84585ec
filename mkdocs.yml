site_name: marl_attn
site_description: >-
  Concurrent learning of task and attention control in the decision space: a PettingZoo
  E-puck road in PyBullet, the paper's learners and its three-phase training.
docs_dir: docs
site_dir: site
strict: true

theme:
  name: material
  features:
    - navigation.sections
    - navigation.top
    - navigation.footer
    - content.code.copy
    - search.highlight
  palette:
    - scheme: default
      primary: indigo
      toggle: {icon: material/weather-night, name: Dark mode}
    - scheme: slate
      primary: indigo
      toggle: {icon: material/weather-sunny, name: Light mode}

nav:
  - Home: index.md
  - The idea: idea.md
  - Installation: install.md
  - User guide: guide.md
  - Tutorials:
      - tutorials/index.md
      - 1. Quickstart: tutorials/quickstart.md
      - 2. Author a scenario: tutorials/scenario.md
      - 3. Plug your own agent: tutorials/own-agent.md
      - 4. Reproduce the paper: tutorials/reproduce.md
      - 5. Be the advisor: tutorials/advisor.md
      - 6. Train with Stable-Baselines3: tutorials/sb3.md
      - 7. Plug in your own agents: tutorials/plug-in.md
  - Reference:
      - The environment: reference/env.md
      - Agents and training: reference/agents.md
      - Scenario files: reference/scenario.md
      - Command line: reference/cli.md
  - Results:
      - The paper's numbers: results.md
      - Performance: performance.md
  - Docs that run: contributing.md
  - Changelog: changelog.md

hooks:
  - docs/hooks.py

exclude_docs: |
  hooks.py
  __pycache__/

watch:
  - marl_attn
  - scenarios
  - CHANGELOG.md

validation:
  omitted_files: warn
  absolute_links: warn
  unrecognized_links: warn
  anchors: warn

plugins:
  - search
  - mkdocstrings:
      default_handler: python
      handlers:
        python:
          paths: [.]
          options:
            docstring_style: google
            show_source: false
            show_root_heading: true
            show_root_full_path: true
            heading_level: 2
            members_order: source
            merge_init_into_class: true
            separate_signature: true
            show_signature_annotations: true
            show_symbol_type_heading: true
            filters: ["!^_"]

markdown_extensions:
  - admonition
  - attr_list
  - md_in_html
  - tables
  - toc:
      permalink: true
  - pymdownx.details
  - pymdownx.highlight:
      anchor_linenums: true
  - pymdownx.inlinehilite
  - pymdownx.snippets:
      # --8<-- "PATH" includes a repository file (paths from the repository's root);
      # a missing file fails the build
      base_path: [.]
      check_paths: true
  - pymdownx.superfences:
      # "python skip-test" and the like: the words after the language are for
      # tests/docs/test_docs.py (see docs/contributing.md), the page shows the code
      relaxed_headers: true
      custom_fences:
        - name: mermaid
          class: mermaid
          format: !!python/name:pymdownx.superfences.fence_code_format
