# A 950 m sea wall across the route, 10 m thick, reaching 120 m further on one side: the
# short way round is to the north-west end.
name: long_wall
start: [0, 0]
goal: [900, 900]
obstacles:
  - {polygon: [[830, 70], [837, 77], [165, 749], [158, 742]]}
origin: {lat: -35.363262, lon: 149.165237}
planner: {}
