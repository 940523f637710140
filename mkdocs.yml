site_name: usps
site_description: UAV slung-payload dynamics and controllers, derived, generated as embedded C, and cross-checked
docs_dir: docs
strict: true
theme:
  name: material
  features:
    - navigation.sections
    - content.code.copy
markdown_extensions:
  - tables
  - admonition
  - toc:
      permalink: true
  - pymdownx.highlight
  - pymdownx.superfences
plugins:
  - search
  - mkdocstrings:
      handlers:
        python:
          paths: [src]
          options:
            docstring_style: sphinx
            show_source: false
            show_root_heading: true
            members_order: source
            filters: ["!^_"]
nav:
  - Home: index.md
  - Guides:
      - Scenarios and the command line: cli.md
      - Python: python.md
      - References: references.md
      - The flight-like loop: flight-loop.md
      - Estimators: estimators.md
      - Flying on a swing estimate: swing-estimator.md
      - The tether on S² and slack flight: tether.md
      - Driving the controller from your loop: external-loops.md
      - Sweeps: sweeps.md
      - Gymnasium environments: gym.md
      - Firmware integration and the C API: firmware.md
  - Reference:
      - Settings: settings.md
      - API: api.md
      - Paper check: paper-check.md
      - Robustness: robustness.md
      - Benchmarks: benchmarks.md
      - Architecture: architecture.md
