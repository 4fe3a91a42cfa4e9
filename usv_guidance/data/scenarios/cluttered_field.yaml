# A cluttered anchorage: fifteen islands and moored hulls of 15-45 m radius spread over the
# route, plus one hull inside the goal's repulsion range.
name: cluttered_field
start: [0, 0]
goal: [900, 900]
obstacles:
  - {center: [120, 150], radius: 25}
  - {center: [230, 260], radius: 35}
  - {center: [180, 420], radius: 30}
  - {center: [330, 160], radius: 30}
  - {center: [380, 360], radius: 45}
  - {center: [470, 540], radius: 30}
  - {center: [540, 400], radius: 25}
  - {center: [610, 620], radius: 40}
  - {center: [420, 700], radius: 35}
  - {center: [700, 480], radius: 30}
  - {center: [760, 760], radius: 25}
  - {center: [650, 850], radius: 20}
  - {center: [850, 650], radius: 30}
  - {center: [560, 250], radius: 20}
  - {center: [300, 600], radius: 15}
  - {center: [935, 880], radius: 15}
origin: {lat: -35.363262, lon: 149.165237}
planner: {}
