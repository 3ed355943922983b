# The paper's crank (section 4): a free crank about a vertical axis, its handle tied to the
# end-effector by a point-to-point constraint (the closed chain). The run's radius, centre,
# inertia and friction are parameters (crank.radius, crank.centre, crank.inertia,
# crank.friction, docs/ros2.md); what is fixed is here.
kind: crank                  # how ric_sim.environment_bodies builds it
urdf: crank.urdf             # the crank's body, in this folder
parameters:
  mass: 0.1                  # the crank link's mass [kg] (its rotation sees crank.inertia only)
  constraint_max_force: 1.0e6   # [N] the closed chain's constraint holds up to this force
