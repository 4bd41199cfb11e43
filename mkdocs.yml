# Documentation site: `pip install -e '.[docs]'`, then `mkdocs serve` (or `mkdocs build --strict`).
site_name: kresling_jax
site_description: JAX-accelerated, differentiable simulator of Kresling origami deployment
docs_dir: docs
site_dir: site
strict: true
exclude_docs: |
  /_hooks/
  *.py

theme:
  name: material
  features:
    - navigation.sections
    - navigation.top
    - content.code.copy
    - toc.follow
  palette:
    - scheme: default
      toggle:
        icon: material/brightness-7
        name: Dark mode
    - scheme: slate
      toggle:
        icon: material/brightness-4
        name: Light mode

hooks:
  - docs/_hooks/site_files.py

markdown_extensions:
  - admonition
  - attr_list
  - md_in_html
  - tables
  - toc:
      permalink: true
  - pymdownx.details
  - pymdownx.highlight
  - pymdownx.superfences
  - pymdownx.snippets:
      base_path: [!relative $config_dir]
      check_paths: true

plugins:
  - search
  - mkdocs-jupyter:
      include: ["notebooks/*.ipynb"]
      execute: false
      include_source: true
      ignore_h1_titles: true
      cache: false
  - mkdocstrings:
      default_handler: python
      handlers:
        python:
          paths: ["."]
          options:
            docstring_style: null
            show_source: false
            show_root_heading: false
            show_root_toc_entry: false
            show_symbol_type_heading: true
            show_symbol_type_toc: true
            heading_level: 2
            members_order: source
            filters: ["!^_"]
            show_submodules: false
            separate_signature: true
            show_signature_annotations: true
            signature_crossrefs: false
            merge_init_into_class: true
            show_if_no_docstring: false

nav:
  - Home: index.md
  - The command line: cli.md
  - Choosing speed or accuracy: speed.md
  - Theory: model.md
  - The paper, side by side: paper.md
  - Conventions the paper leaves open: conventions.md
  - Benchmarks: benchmarks.md
  - Basin maps on several processes: launch.md
  - Views and files for other tools: exchange.md
  - Notebooks:
      - notebooks/README.md
      - Geometry and energy: notebooks/01_geometry_and_energy.ipynb
      - Stability regions: notebooks/02_stability_regions.ipynb
      - Deployment dynamics: notebooks/03_deployment_dynamics.ipynb
      - Basins of attraction: notebooks/04_basins.ipynb
      - Off-axis motion: notebooks/05_off_axis.ipynb
      - Linear modes: notebooks/06_modes.ipynb
      - Design optimisation: notebooks/07_design_optimisation.ipynb
      - Speed versus accuracy: notebooks/08_speed_vs_accuracy.ipynb
      - Conventions: notebooks/09_conventions.ipynb
      - Compression tests: notebooks/10_compression_test.ipynb
      - Loads and isolation: notebooks/11_isolation.ipynb
      - Calibration to a bench test: notebooks/12_calibration.ipynb
  - API reference:
      - geometry: api/geometry.md
      - energy: api/energy.md
      - dynamics: api/dynamics.md
      - loads: api/loads.md
      - rotations: api/rotations.md
      - simulation: api/simulation.md
      - scenes: api/scenes.md
      - statics: api/statics.md
      - compression: api/compression.md
      - continuation: api/continuation.md
      - modes: api/modes.md
      - response: api/response.md
      - basins: api/basins.md
      - reliability: api/reliability.md
      - design: api/design.md
      - optimize: api/optimize.md
      - problems: api/problems.md
      - units: api/units.md
      - calibration: api/calibration.md
      - pattern: api/pattern.md
      - plotting: api/plotting.md
      - exchange: api/exchange.md
