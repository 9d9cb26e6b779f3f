# Prefect deployments of the factory stages, for `prefect deploy --all` against a Prefect server with a process
# work pool (`prefect work-pool create factory --type process`, then `prefect worker start --pool factory`).
# On one machine, `opt2vla serve` does the same without a work pool: it starts the server (UI on
# http://127.0.0.1:4200) and serves these deployments itself.
name: opt2vla
prefect-version: 3.9.4

pull:
  - prefect.deployments.steps.set_working_directory:
      directory: "{{ $OPT2VLA_ROOT }}"

deployments:
  - name: factory
    entrypoint: flows/factory.py:factory
    description: The whole chain on one preset, cached stage by stage; scheduled rebuilds.
    parameters:
      preset: local
      store: .factory/store
    schedules:
      - cron: "0 3 * * 1"  # Mondays 03:00; remove or set `active: false` to turn rebuilds off
        timezone: UTC
        active: true
    work_pool: {name: factory}

  - name: to_generation
    entrypoint: flows/to_generation.py:to_generation
    description: Whole-body TO reference libraries per skill.
    parameters:
      preset: local
      store: .factory/store
    work_pool: {name: factory}

  - name: fct_training
    entrypoint: flows/fct_training.py:fct_training
    description: Force-conditioned PPO controllers (MO / FC / FCT) per skill.
    parameters:
      preset: local
      store: .factory/store
    work_pool: {name: factory}

  - name: rollouts
    entrypoint: flows/rollouts.py:rollouts
    description: Rollout shards recorded by the FCT controllers (camera, proprioception, forces, MCAP).
    parameters:
      preset: local
      store: .factory/store
    work_pool: {name: factory}

  - name: release
    entrypoint: flows/release.py:release
    description: "The versioned dataset release: LeRobot v3.0, GR00T v2.1, MCAP, card."
    parameters:
      preset: local
      store: .factory/store
    work_pool: {name: factory}

  - name: vla_training
    entrypoint: flows/vla_training.py:vla_training
    description: The VLA planner variants (C0-C8) fine-tuned on a release (frozen features cached).
    parameters:
      preset: local
      store: .factory/store
    work_pool: {name: factory}

  - name: vla_evaluation
    entrypoint: flows/vla_evaluation.py:vla_evaluation
    description: Closed-loop VLA + FCT evaluation with the paper's protocol (Tables II-IV, oracles).
    parameters:
      preset: local
      store: .factory/store
    work_pool: {name: factory}

  - name: paper_comparison
    entrypoint: flows/vla_evaluation.py:paper_comparison
    description: "The paper's comparison on one release: every planner and seed trained where missing, then every row scored."
    parameters:
      preset: local
      store: .factory/store
    work_pool: {name: factory}
