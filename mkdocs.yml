site_name: rrr3-gym
site_description: Simulator, Gymnasium environment and control/RL benchmark for a 3-RRR planar parallel manipulator
docs_dir: docs
site_dir: site
strict: true
hooks:
  - scripts/mkdocs_hooks.py

theme:
  name: material
  features:
    - navigation.sections
    - content.code.copy

nav:
  - Home: index.md
  - The robot model: model.md
  - The environment: environment.md
  - Realism: realism.md
  - Constraints and safety costs: safety.md
  - Controllers and the paper's claims: controllers.md
  - Learned agents and the leaderboard: agents.md
  - Sweeps: sweeps.md
  - The JAX backend:
      - Overview: jax.md
      - Gradients: jax_gradients.md
      - Realism in JAX: jax_realism.md
      - Baselines and benchmark: jax_baselines.md
  - Performance: performance.md
  - Validation: validation.md
  - API reference:
      - rrr3_gym: api/rrr3_gym.md
      - rrr3_gym.kinematics: api/kinematics.md
      - rrr3_gym.dynamics: api/dynamics.md
      - rrr3_gym.simulator: api/simulator.md
      - rrr3_gym.closed_loop: api/closed_loop.md
      - rrr3_gym.realism: api/realism.md
      - The environments: api/envs.md
      - controllers: api/controllers.md
      - agents.policy: api/policy.md

markdown_extensions:
  - tables
  - admonition
  - toc:
      permalink: true
  - pymdownx.superfences

plugins:
  - search
  - mkdocstrings:
      handlers:
        python:
          paths: [.]
          options:
            show_source: false
            show_attribute_values: false
            show_root_heading: true
            members_order: source
            docstring_style: null
            filters: ["!^_"]
