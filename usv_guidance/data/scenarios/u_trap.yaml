# The paper's case 2 (Fig. 4b/5b): a concave (U-shaped) group of overlapping circles whose
# opening faces the vessel, on the straight line to the goal; plain APF is drawn into the cup
# and stalls at its bottom. A further obstacle lies inside the goal's repulsion range.
name: u_trap
start: [0, 0]
goal: [900, 900]
obstacles:
  - {center: [507.8, 352.2], radius: 20}
  - {center: [529.7, 383.5], radius: 20}
  - {center: [539.6, 420.4], radius: 20}
  - {center: [536.3, 458.5], radius: 20}
  - {center: [520.1, 493.1], radius: 20}
  - {center: [493.1, 520.1], radius: 20}
  - {center: [458.5, 536.3], radius: 20}
  - {center: [420.4, 539.6], radius: 20}
  - {center: [383.5, 529.7], radius: 20}
  - {center: [352.2, 507.8], radius: 20}
  - {center: [940, 900], radius: 10}
origin: {lat: -35.363262, lon: 149.165237}
planner: {}
