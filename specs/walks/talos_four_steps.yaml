# Talos walks four steps forward (casplan walk specs/walks/talos_four_steps.yaml --view):
# half-sitting on both feet, then per step shift the weight onto the stance foot and swing the
# other foot 10 cm ahead of it. The phases are casplan's Talos phases (casplan/data/humanoid/),
# each compiled once; `phases: {shift: FILE, ...}` would give specs of your own.
format: casplan-walk-v1
robot:
  model: talos
  named_state: half_sitting
  place_on_ground: [left_sole_link, right_sole_link]
steps: 4
step_length: 0.1
first: left
feet: [left_sole_link, right_sole_link]
solver: ipopt
