site_name: graspopt
site_description: >-
  Convex-optimisation grasp planning for multifingered hands: the incircle grasp-centre method,
  friction-cone SOCP and pyramid QP baselines, a simulated cross-laser sensor, a planner.
docs_dir: docs
strict: true
exclude_docs: |
  _ext/
hooks:
  - docs/_ext/site_markup.py   # the notebooks' TeX as MathML (no MathJax: the site builds and reads offline)
theme:
  name: material
  font: false            # no web fonts: the site builds and reads offline
  features:
    - navigation.sections
    - content.code.copy
markdown_extensions:
  - admonition
  - tables
  - toc:
      permalink: true
  - pymdownx.superfences
  - pymdownx.arithmatex:
      generic: true
plugins:
  - search
  - mkdocs-jupyter:
      include: ["notebooks/*.ipynb"]
      execute: true
      # No cache: its key is the notebook's text alone, so a cached page would keep the outputs of
      # older code, or of the other GRASPOPT_NB_SMALL size.
      cache: false
      allow_errors: false
      include_source: true
  - mkdocstrings:
      handlers:
        python:
          paths: [.]
          options:
            # the docstrings' reStructuredText roles and maths as Markdown and MathML
            extensions: [docs/_ext/site_markup.py]
            docstring_style: numpy
            show_source: false
            show_root_heading: true
            members_order: source
            show_if_no_docstring: false
            filters: ["!^_"]
nav:
  - Home: index.md
  - The paper's method: method.md
  - Conventions and errata: conventions.md
  - How-to:
      - Your own mesh: howto/own-mesh.md
      - Your own hand: howto/own-hand.md
      - Choosing a method: howto/choosing-a-method.md
      - Viewing a grasp: howto/viewer.md
      - Grasp datasets: howto/datasets.md
  - Grasp files: plan_file.md
  - Architecture: architecture.md
  - Benchmark report: benchmarks/report.md
  - Notebooks:
      - The incircle construction: notebooks/01_incircle_construction.ipynb
      - Method comparison: notebooks/02_method_comparison.ipynb
      - Vision robustness: notebooks/03_vision_robustness.ipynb
      - The physics check: notebooks/04_physics_check.ipynb
  - API reference:
      - Contacts: reference/contacts.md
      - Incircle geometry: reference/incircle.md
      - Grasp intensity: reference/intensity.md
      - Problems and solvers: reference/solvers.md
      - Hands: reference/hand.md
      - Shipped hands: reference/hands.md
      - Your own hand: reference/hand_spec.md
      - Inverse kinematics: reference/ik.md
      - Workspace: reference/workspace.md
      - Collision: reference/collision.md
      - Objects: reference/objects.md
      - Mesh units: reference/units.md
      - Closest points on a mesh: reference/proximity.md
      - Vision: reference/vision.md
      - Planner: reference/planner.md
      - Grasp files: reference/plan_file.md
      - Metrics: reference/metrics.md
      - Simulation: reference/sim.md
      - Datasets: reference/dataset.md
      - Dask client: reference/cluster.md
      - Viewer: reference/viewer.md
      - Pictures: reference/viz.md
      - Errors: reference/errors.md
