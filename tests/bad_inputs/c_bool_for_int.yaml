planner:
  pso: {iterations: true}
