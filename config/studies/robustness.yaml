# The default robustness study: the paper's projection (ric) against the dynamically
# consistent one on the paper's crank turn and on the iiwa's circle (iiwa_circle, at its
# joint friction of 0.1 Nms/rad, where ric is stable), with a model error in every run
# (each link's mass and inertia off by up to 10 %, drawn from the run's seed: the
# simulator's arm, not the controller's model), 0, 1 or 2 control steps of extra
# measurement delay, and with and without white noise of 0.5 N on the force sensor (the
# iiwa's circle has no contact, but its law feeds the measured wrench back: the noise
# reaches it too). Each scenario runs its own duration (paper 3 s, iiwa_circle 5 s).
# 2 scenarios x 2 modes x 3 delays x 2 noises = 24 cells x 9 runs = 216 runs, each with
# the stability margin at 8 postures of its path (its `stable`, docs/metrics.md).
#   .venv/bin/ric study config/studies/robustness.yaml
name: robustness
repetitions: 9
seed: 2026
margin: 8
grid:
  scenario: [paper, iiwa_circle]
  ric_controller.mode: [ric, consistent]
  ric_sim.perturb.delay_steps: [0, 1, 2]
  ric_sim.ft.noise_std: [0.0, 0.5]
  ric_sim.perturb.mass_rel: [0.1]
  ric_sim.perturb.inertia_rel: [0.1]
random:
  ric_sim.perturb.seed: {integers: [1, 1000000]}   # the model error of the run
  ric_sim.ft.seed: {integers: [1, 1000000]}        # its sensor noise
