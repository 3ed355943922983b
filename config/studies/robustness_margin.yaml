# The robustness study's grid without the F/T noise, one run per cell, each with the
# stability margin at 8 postures of its path: a quick look (12 runs) at the verdicts the
# full study (robustness.yaml, docs/studies.md) gives.
#   .venv/bin/ric study config/studies/robustness_margin.yaml
name: robustness_subset
repetitions: 1
seed: 2026
margin: 8
grid:
  scenario: [paper, iiwa_circle]
  ric_controller.mode: [ric, consistent]
  ric_sim.perturb.delay_steps: [0, 1, 2]
  ric_sim.ft.noise_std: [0.0]
  ric_sim.perturb.mass_rel: [0.1]
  ric_sim.perturb.inertia_rel: [0.1]
random:
  ric_sim.perturb.seed: {integers: [1, 1000000]}
  ric_sim.ft.seed: {integers: [1, 1000000]}
