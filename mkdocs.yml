site_name: crowdenv
site_description: A Gymnasium benchmark for robot navigation among recorded pedestrians.
repo_url: ""
docs_dir: docs
strict: true
theme:
  name: mkdocs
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
          options:
            docstring_style: sphinx
            show_source: false
            show_root_heading: true
            show_signature_annotations: true
            separate_signature: true
            members_order: source
            filters: ["!^_"]
nav:
  - Home: index.md
  - Environments: environment.md
  - Pedestrian settings: settings.md
  - Forecaster: forecaster.md
  - Metrics: metrics.md
  - Planners and baselines: planners.md
  - Training: training.md
  - Evaluation: evaluation.md
  - Sweeps: sweeps.md
  - Performance: performance.md
  - Results: results.md
  - Findings: findings.md
  - API reference:
      - Environments: api/envs.md
      - Forecasters: api/predictor.md
      - Forecast metrics: api/metrics.md
      - Robot policies: api/agents.md
