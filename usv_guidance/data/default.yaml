# usv-guidance default configuration.
# Three sections, each owned by the module that reads it:
#   planner: the improved APF + PSO planner (usv_guidance/planner.py, PlannerConfig)
#   service: the MAVLink companion service (usv_guidance/service.py, ServiceConfig)
#   sim:     the built-in mock SITL (usv_guidance/sim/config.py, SimConfig)
# Every key is optional (its default is the value shown); an unknown key is an error.

planner: {}

service: {}

sim: {}
