# The default robustness study: the paper's projection against the dynamically consistent
# one on the paper's crank turn, with a model error in every run (each link's mass and
# inertia off by up to 10 %, its centre of mass by up to 5 mm, drawn from the run's seed)
# and with and without noise on the force sensor. 2 x 2 cells x 50 runs = 200 runs.
#   .venv/bin/ric study config/studies/robustness.yaml
name: robustness
config: config/crank_task.yaml
duration: 3.0
repetitions: 50
seed: 2026
grid:
  ric_controller.mode: [ric, consistent]
  ric_sim.ft.noise_std: [0.0, 0.5]
  ric_sim.perturb.mass_rel: [0.1]
  ric_sim.perturb.inertia_rel: [0.1]
  ric_sim.perturb.com_shift_m: [0.005]
random:
  ric_sim.perturb.seed: {integers: [1, 1000000]}
