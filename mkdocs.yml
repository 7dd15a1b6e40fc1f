# The documentation site: `mkdocs build --strict` (README, command 2; CI) writes it to site/, `mkdocs serve` shows it.
# Nothing is fetched at build time; the pages load MathJax for the equations when viewed.
site_name: bfr-gym
site_description: Gymnasium environments for learning null-space policies of redundant arms with bounded functional redundancy
repo_name: bfr-gym
docs_dir: docs
site_dir: site
exclude_docs: |
  hooks/
strict: true
validation:
  nav:
    omitted_files: warn
    not_found: warn
  links:
    not_found: warn
    anchors: warn
    absolute_links: warn
    unrecognized_links: warn

theme:
  name: material
  font: false  # the system's fonts: no font service is asked when a page is viewed
  features:
    - navigation.sections
    - navigation.indexes
    - navigation.top
    - content.code.copy
    - search.highlight
  palette:
    - scheme: default
      primary: indigo
      toggle:
        icon: material/brightness-7
        name: Dark mode
    - scheme: slate
      primary: indigo
      toggle:
        icon: material/brightness-4
        name: Light mode

nav:
  - Home: index.md
  - Getting started: getting-started.md
  - Environments:
      - environments/index.md
      - LineTracking-v2: environments/line-tracking.md
      - RandomLine-v3: environments/random-line.md
      - RandomPath-v2: environments/random-path.md
      - ObstacleLine-v3: environments/obstacle-line.md
  - Robots: robots.md
  - Controller and guarantee: controller.md
  - The paper's case study: paper.md
  - Training and evaluation: training.md
  - Sweeps, RLlib, rl-zoo3: scaling.md
  - Results:
      - results/index.md
      - Every configuration tried: results/policies.md
      - ObstacleLine-v3: obstacles.md
      - Speed: results/speed.md
      - Earlier speed measurements: speed_history.md
  - Facts relied on: facts.md
  - API reference:
      - api/index.md
      - bfr_gym: api/bfr_gym.md
      - bfr_gym.envs: api/envs.md
      - bfr_gym.control: api/control.md
      - bfr_gym.robot: api/robot.md
      - bfr_gym.core: api/core.md
      - agents: api/agents.md

hooks:
  - docs/hooks/env_pages.py

plugins:
  - search
  - autorefs:
      # An object shown on its env page and in the API reference: links go to the nearer one.
      resolve_closest: true
  - mkdocstrings:
      default_handler: python
      handlers:
        python:
          paths: [.]
          options:
            docstring_style: google
            # The docstrings mix styles; a parse that guesses wrong shows the text as written, it fails nothing.
            docstring_options:
              warnings: false
            extensions:
              - docs/hooks/sphinx_roles.py:SphinxRoles
            heading_level: 2
            members_order: source
            merge_init_into_class: true
            separate_signature: true
            show_signature_annotations: false
            show_source: false
            show_bases: true
            show_root_heading: true
            show_root_full_path: true
            show_symbol_type_heading: true
            show_symbol_type_toc: true
            summary: true

markdown_extensions:
  - abbr
  - admonition
  - attr_list
  - footnotes
  - md_in_html
  - tables
  - toc:
      permalink: true
  - pymdownx.arithmatex:
      generic: true
  - pymdownx.details
  - pymdownx.highlight
  - pymdownx.inlinehilite
  - pymdownx.snippets:
      base_path: [.]
      check_paths: true
  - pymdownx.superfences

extra_css:
  - stylesheets/extra.css

extra_javascript:
  - javascripts/mathjax.js
  - https://cdn.jsdelivr.net/npm/mathjax@3/es5/tex-mml-chtml.js
