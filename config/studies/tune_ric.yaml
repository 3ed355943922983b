# The paper's crank turn under its own projection (ric): the desired joint impedance and
# the weighting of joints 1 and 4 (the joints W favours) that keep those joints stillest,
# with the crank's tracking error within 3.3 deg (the paper's run: 3.229 deg) and a stable,
# healthy run. 6 rounds of 12 runs.
#   .venv/bin/ric tune config/studies/tune_ric.yaml
name: tune_ric
config: config/crank_task.yaml
duration: 3.0
seed: 19
fixed:
  ric_controller.mode: ric
space:
  ric_controller.K_j_des[0,3]: {log_uniform: [300.0, 300000.0]}  # paper: 1000 Nm/rad
  ric_controller.B_j_des[0,3]: {log_uniform: [0.5, 200.0]}       # paper: 2 Nms/rad
  ric_controller.M_j_des[0,3]: {log_uniform: [0.0001, 0.03]}     # paper: 0.001 kg m^2
  ric_controller.weight[0,3]: {log_uniform: [5.0, 5000.0]}       # paper: 50
minimise: [joint_excursion_deg.joint1, joint_excursion_deg.joint4]
constraints:
  crank_tracking_max_deg: {max: 3.3}
  stable: true
  healthy: true
rounds: 6
samples: 12
shrink: 0.6
