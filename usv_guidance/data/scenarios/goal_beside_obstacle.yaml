# Goal unreachable under plain APF (GNRON): an island 22 m beyond the goal repels more than
# the vanishing attraction near the goal, so the traditional field stops short; the improved
# repulsion of Eq. (8) is scaled by the squared goal distance and vanishes at the goal.
name: goal_beside_obstacle
start: [0, 0]
goal: [900, 900]
obstacles:
  - {center: [930, 930], radius: 20}
  - {center: [300, 420], radius: 40}
origin: {lat: -35.363262, lon: 149.165237}
planner: {}
