# A breakwater across the route with one 60 m gate, offset 100 m from the straight line: the
# planner must turn into the gate and pass between two walls that both repel.
name: narrow_gate
start: [0, 0]
goal: [900, 900]
obstacles:
  # wall from the gate's south-east edge outwards (along n - e, 10 m thick)
  - {polygon: [[548.8, 351.2], [830.9, 69.1], [837.9, 76.1], [555.9, 358.3]]}
  # wall from the gate's north-west edge outwards
  - {polygon: [[506.4, 393.6], [111.9, 788.1], [118.9, 795.1], [513.5, 400.7]]}
origin: {lat: -35.363262, lon: 149.165237}
planner: {}
