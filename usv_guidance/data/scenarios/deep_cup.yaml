# A deep concave pier (one simple polygon, 20 m walls, a cavity about 350 m wide and 370 m
# deep) whose mouth faces the vessel on the straight line: the field inside is a dead end.
name: deep_cup
start: [0, 0]
goal: [900, 900]
obstacles:
  - polygon: [[240, 520], [520, 800], [800, 520], [520, 240], [505.9, 254.1], [771.7, 520],
              [520, 771.7], [268.3, 520], [254.1, 505.9]]
origin: {lat: -35.363262, lon: 149.165237}
planner: {}
