# The paper's case 1 (Fig. 4a/5a): vessel, obstacle and goal on one line, so plain APF's
# repulsion cancels the attraction exactly; a second obstacle sits inside the goal's
# repulsion range (rho0 = 60 m), the goal-unreachable case the improved repulsion fixes.
name: collinear
start: [0, 0]
goal: [900, 900]
obstacles:
  - {center: [450, 450], radius: 20}
  - {center: [940, 900], radius: 10}
origin: {lat: -35.363262, lon: 149.165237}
planner: {}
