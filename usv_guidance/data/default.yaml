# usv-guidance default configuration.
# Five sections, each owned by the module that reads it:
#   planner: the improved APF + PSO planner (usv_guidance/planner/settings.py, PlannerConfig)
#   service: the MAVLink companion service (usv_guidance/guidance/service.py, ServiceConfig)
#   sim:     the built-in mock SITL (usv_guidance/sim/config.py, SimConfig)
#   colregs: other vessels and the rules of the road (usv_guidance/planner/traffic/colregs.py, ColregsConfig)
#   boat:    the boat's draft against ENC chart depths (usv_guidance/scenario/enc.py, DepthRules)
# Every key is optional (its default is the value shown); an unknown key is an error.

planner:
  # Paper's Table 1 is an image missing from the text: these values reproduce its behaviour
  # (plain APF stalls in both paper cases; the improved planner escapes and reaches the goal).
  step_m: 5.0                # kinematic step per iteration, m: ~250 steps over the 1.27 km case
  goal_tolerance_m: 5.0      # reached within one step of the goal
  max_turn_deg: 60.0         # improved only: largest commanded heading change per step, degrees (a boat at
                             # 2 m/s covers a 5 m step in 2.5 s; ~25 deg/s yaw rate); 180 = no limit (the paper)
  apf:
    k_att: 1.0               # attraction gain K_att (Eq. 1-2): U_att ~ 1e5 at 450 m, the scale Eq. 15 divides by
    k_rep: 6.0               # improved repulsion gain (Eq. 8-11): balances attraction ~15 m off a 20 m circle mid-route
    k_rep_traditional: 4.0e+6 # plain repulsion gain (Eq. 3-4): the same ~15 m stand-off mid-route, so the baselines compare
    rho0_m: 60.0             # repulsion range rho0, m, from the boundary: about one obstacle radius (20-60 m)
    min_distance_m: 0.5      # rho_o clamp, m: keeps forces finite on contact (never reached with safety on)
  trap:
    history: 4               # step 1: positions remembered (the paper's 4)
    displacement_ratio: 3.0  # step 1: trapped when moved < 3 x step over those 4 (free motion covers 4 x step)
    force_epsilon: 1.0e-9    # step 1: |F| below this counts as the zero-force trap
    severe_enclosure: 0.6    # step 2: Eq. 14 score above this is "severely enclosed" (the paper's 0.6)
    enclosure_reading: boundary # Eq. 14 bearings: "obstacles" (paper: one per repelling obstacle, so a one-polygon
                             # cup scores 0) or "boundary" (plus polygon boundary points within rho0; same on circles)
    limit_cycle: true        # improvement: a return within cycle_radius_ratio x step of a position held at least
                             # cycle_min_lag steps before, with the best goal distance not a step better since, is a
                             # limit cycle (an orbit or a slow oscillation, which step 1 never sees): escaped by the
                             # visibility route to the goal itself (else as a trap); events say cause: limit_cycle
    cycle_window: 200        # positions remembered for it (1 km at 5 m steps: orbits up to ~300 m across)
    cycle_min_lag: 12        # a return sooner than this is step 1's business (3 x its 4 positions)
    cycle_radius_ratio: 1.0  # "back where it was": within this x the step
  pso:
    particles: 30            # swarm size in an ordinary trap
    iterations: 40           # iterations in an ordinary trap
    search_radius_m: 180.0   # search disc radius, m: 3 x rho0, room for the Eq. 15 optimum at 1.5 x rho0
    severe_particles: 60     # step 2 escalation: twice the particles ...
    severe_iterations: 80    # ... twice the iterations ...
    severe_search_radius_m: 450.0  # ... and a much larger disc (7.5 x rho0) to get out of a cup
    sector_share: 0.8        # step 4: share of particles seeded in the free sector outside the tangents
    min_radius_fraction: 0.25  # sector particles start this fraction of the radius out (not at the minimum)
    w_start: 0.9             # inertia w falls 0.9 -> 0.4 (Shi & Eberhart): global search first
    w_end: 0.4
    c1_start: 2.5            # cognitive c1 falls 2.5 -> 0.5 (TVAC, Ratnaweera et al. 2004)
    c1_end: 0.5
    c2_start: 0.5            # social c2 rises 0.5 -> 2.5 (TVAC): local refinement later
    c2_end: 2.5
    max_velocity_fraction: 0.2  # velocity clamp as a fraction of the search radius per iteration
    patience: 12             # stop early when gbest has not improved for this many iterations
    tolerance: 1.0e-6        # relative improvement of gbest that counts as progress
    sector_constraint: false # option: only targets inside the free sector (step 4 as a hard rule; measured worse)
    weights:
      w_p: 1.0               # Eq. 15 weight of the potential U_p / 1e5
      w_d: 1.0               # Eq. 15 weight of (d_cur / rho0 - 1.5)^2
      w_a: 1.0               # Eq. 15 weight of (1 - cos theta)
      reward: 1.0            # Eq. 15 base reward lambda, for particles passing step 5's filters
      potential_scale: 1.0e+5 # Eq. 15 divides U_p by 1e5
      distance_ratio: 1.5    # Eq. 15 preferred distance from the minimum, in rho0 (the paper's 1.5)
      w_g: 0.0               # improvement, off: weight of the detour length via the particle (measured no gain)
  escape:
    k_virtual: 1.0           # step 8: virtual-target attraction gain, the same form and gain as K_att
    release_distance_m: 10.0 # step 9: the target counts as reached within this (or one step)
    min_travel_m: 10.0       # step 9: the force-turned rule applies only this far from the minimum
    max_steps: 400           # an escape still running after this many steps has failed
    remember_minima: true    # improvement: a potential bump on each escaped minimum, not drawn back
    minima_gain: 3.0         # bump slope ~ 3 x the attraction that made the minimum
    minima_sigma_m: 40.0     # bump width, m: a fraction of rho0 so it does not block passages
    line_of_sight: true      # improvement: the target must be visible from the minimum
    target_beyond_release: true # improvement: no target within the release distance of the minimum (it would be
                             # "reached" at once: on u_trap such a target wasted the first escape)
    redetect: true           # a trap while heading for the target fails the escape and re-plans (off: measured worse)
    boundary_fallback: true  # improvement: a repeat trap (the swarm's target did not get out) falls back to ...
    fallback: visibility     # ... the shortest route on the known map (visibility graph; median path 1.06 x optimum
                             # on random fields) or "boundary": tangent-bug boundary following, map-free (1.10 x)
    repeat_scope: leg        # which trap is a repeat: any after the leg's first (leg), or one within
                             # revisit_radius_m of an earlier one (radius; real coasts: the next bay was km on)
    revisit_radius_m: 30.0   # repeat_scope radius: a trap this close to an earlier one on the leg is a repeat
    follow_distance_m: 8.0   # boundary-following stand-off, m (tuned on random fields: 1.10 vs 1.13 at 15 m)
    follow_max_steps: 1500   # a boundary follow still running after this many steps has failed; a visibility
                             # route gets its own length in steps on top (a fixed 1500 failed routes round
                             # real coasts' long islands half-way, 7.5 km in, and the field went back into the bays)
    route_max_expansions: 4000 # visibility route: A* node expansions allowed per route (bounds the search's
                             # time; random fields need < 100; a real coast's way round a 10 km island needs
                             # more: at 400 two of 24 coastline pairs fell back to boundary following and
                             # stopped, at 4000 all were reached, same results elsewhere; docs/benchmarks.md)
  safety:
    enabled: true            # improvement: never command a step whose segment enters an obstacle
    margin_m: 4.0            # keep step segments this far from obstacle boundaries, m: hull radius (1 m)
                             # + the 2-3 m a boat following a carrot strays; at 2 m, 2 of 3 clean
                             # closed-loop flights past two obstacles grazed one (docs/reliability.md)
    probe_deg: 10.0          # angular resolution of the free-direction search, degrees
  sa:
    trials: 16               # ref [14] baseline: random trial points per step
    t0: 5000.0               # initial temperature, in potential units (~ a step's change of U_att)
    cooling: 0.97            # geometric cooling per step
    t_min: 1.0               # the annealing walk fails below this temperature
  run:
    max_steps: 4000          # offline step budget: 20 km of travel
    no_progress_steps: 600   # offline run stops after this many steps without getting closer to the goal, or
                             # (during an escape) to its virtual target or route vertex: a long detour goes on
    nominal_speed_mps: 2.0   # offline event times: t = step index x step_m / this (the boat's cruise, m/s)

service:
  # --- who is who on the link
  autopilot_sysid: 1          # the autopilot's MAV_SYSID / SYSID_THISMAV; others are ignored
  autopilot_compid: 1         # MAV_COMP_ID_AUTOPILOT1: only this component is listened to
  source_sysid: 1             # our system id: a companion shares the vehicle's (not a GCS id)
  source_compid: 191          # MAV_COMP_ID_ONBOARD_COMPUTER: a companion computer
  # --- planning and time
  planner: improved           # planner name (improved, improved-paper, traditional, sa)
  clock: autopilot            # rates/timeouts follow the autopilot's time_boot_ms (replay fast)
  heartbeat_rate_hz: 1.0      # our HEARTBEAT rate: 1 Hz, as every MAVLink component
  telemetry_rate_hz: 10.0     # positions asked for: 10 Hz = 0.2 m per planner tick at 2 m/s
  # --- setpoints
  setpoint_rate_hz: 5.0       # stream rate; position targets do not expire, 5 Hz tracks turns
  setpoint_frame: local_ned   # local_ned (SET_POSITION_TARGET_LOCAL_NED) or global_int
  setpoint_mode: position     # position carrot (default) or velocity (expires after 3 s)
  lookahead_m: 8.0            # carrot distance: > a tick's travel, < the obstacle spacing
  cruise_speed_m_s: 2.0       # DO_CHANGE_SPEED sent once flying; Rover WP_SPEED default 2
  max_speed_m_s: 3.0          # hard cap on any commanded speed
  # --- safety
  obstacle_margin_m: 3.0      # no carrot segment within this of an obstacle: hull 1 m + 2 m tracking;
                              # the boat's reported position closer than this is a pass under the margin
  hull_radius_m: 1.0          # ... and closer than this a hull contact. Each is an event and a STATUSTEXT; a
                              # contact ends the mission "failed" even at its goal, a pass under the margin is
                              # said in the final reason (guidance/clearance.py) ...
  fail_under_margin: false    # ... and fails the mission too when true
  assist_margin_m: 5.0        # AUTO-assist: take over when the mission's track ahead passes closer
  assist_lookahead_m: 15.0    # AUTO-assist: how far ahead along the track to look (m) ...
  assist_lookahead_s: 7.0     # ... or this long at the boat's speed, whichever is longer
                              # (25 m / 12 s: 49 % of three_circles in GUIDED, this: 40 %)
  slow_zone_m: 15.0           # speed ramps down over this band outside the margin (tighter turns)
  min_speed_m_s: 0.75         # speed at the margin: slow enough to turn inside ~1 m
  geofence_radius_m: 0.0      # 0 = off; else setpoints stay within this of the EKF origin
  geofence_polygon_ned: []    # optional inclusion polygon [[n, e], ...] in metres
  use_autopilot_fence: true   # download the fence: exclusions become obstacles
  charts: []                  # charts (GeoJSON, .shp, .gpkg, ENC .000 or a folder of them) about the EKF origin
  chart_margin_m: 3000        # charts clipped to the boat and goals grown by this, m (0: not)
  stale_timeout_s: 2.0        # no position for this long: stop streaming and command HOLD
  connect_timeout_s: 30.0     # wait this long for the heartbeat (position, origin: readiness)
  command_timeout_s: 1.0      # per COMMAND_LONG try (MAVSDK uses 0.5 s x 3)
  command_retries: 5          # tries per command: 5 gets one through 30 % loss each way 97 %
  ready_timeout_s: 0.0        # 0 = wait for GUIDED + armed forever (the operator's choice)
  readiness_timeout_s: 120.0  # --set-guided/--arm: how long a just-booted autopilot may take to
                              # accept GUIDED and arming (real Rover SITL: ~42 s); 0 = forever
  leg_no_progress_s: 1200.0    # a leg fails (HOLD, event no_progress) after this long without a
                              # new closest approach to its goal (a goal no one can reach: a
                              # vessel moored on it); detours get 1.2 km at cruise; 0 = never
  resume_on_guided: false     # after a pilot's mode change, never take the boat back
  resume_after_stale_hold: true  # our own stale HOLD may be undone once telemetry is fresh
  start_on_guided: true       # run without --mission: fly the autopilot's mission on GUIDED
  end_action: loiter          # at the last goal, in a current: loiter (LOITER: drives back
                              # whenever it drifts past LOIT_RADIUS, station keeping), hold
                              # (HOLD: a boat's motor stops, it drifts with the current), rtl
                              # (RTL: back to home, then loiters there), or none (command
                              # nothing: stays in GUIDED, where a Rover boat loiters at its
                              # last position target; velocity targets stop at GUID_TIMEOUT)
  exit_action: hold           # on SIGINT/SIGTERM while flying: hold, or none
  shutdown_timeout_s: 5.0     # bound on the whole shutdown sequence
  # --- what is said and kept
  statustext: true            # escapes and mission steps to the GCS as STATUSTEXT
  named_value_float: true     # enclosure score as NAMED_VALUE_FLOAT "ENCL" at each trap
  fsync_events: false         # fsync per event line (power-cut safe; costs a disk sync each)
  tlog: true                  # a .tlog of every packet in and out, one per run
  signing_key_file: ""        # MAVLink 2 signing key file; empty = no signing
  signing_required: false     # with a key: reject unsigned or wrongly signed packets

sim:
  preset: calm                # calm: no current, no sensor noise (like ArduPilot SITL); realistic: the block below
  hull_radius_m: 1.0          # hull circle for collision truth (a 2 m boat)
  start_heading_deg: null     # null: face the scenario's first goal at boot
  truth_rate_hz: 10.0         # truth track rows per sim second (contacts are checked every 50 Hz tick)
  sysid: 1                    # SYSID_THISMAV (ArduPilot default); --instance I adds I
  tide_speed_m_s: 0.0         # SIM_TIDE_SPEED at boot, m/s, as on real SITL (any preset; settable by PARAM_SET);
                              # applied only while armed, the speed loop holds speed over ground against it
  tide_dir_deg: 0.0           # SIM_TIDE_DIR: the direction the tide comes FROM (0: from the north, flowing
                              # south); realistic.current_dir_deg is the other way round (flows to)
  plant:                      # the motorboat hull, fitted to ArduPilot's motorboat SITL (docs/fidelity.md)
    tau_u_s: 0.6              # surge response time (1/natural frequency) of Rover's speed loop on
                              # the SITL motorboat: a 0 -> 2 m/s step peaks at 2.2 m/s after 2.2 s
    zeta_u: 0.55              # surge damping ratio (< 1 overshoots, as that step does)
    tau_r_s: 0.2              # yaw-rate lag of Rover's steering-rate loop (FF 0.75 + PI) on SITL
    u_max_m_s: 10.0           # SITL motorboat: 50 N thrust against 0.5 v^2 drag
    u_min_m_s: -10.0          # SITL reverse thrust is symmetric
    r_max_deg_s: 120.0        # ATC_STR_RAT_MAX default
    turn_radius_m: 0.9        # TURN_RADIUS default; SITL turning circle is 1.8 m across
    turn_max_g: 0.6           # ATC_TURN_MAX_G default
  realistic:                  # only with preset: realistic
    current_m_s: 0.3          # Fossen's demo current
    current_dir_deg: 90.0     # flowing toward the east
    current_sigma_m_s: 0.05   # slow Gauss-Markov wander of each current component
    current_tau_s: 300.0      # ... with this correlation time
    gps_sigma_m: 1.0          # GPS correlated (OU) error per axis, u-blox M8/M9 class
    gps_tau_s: 60.0           # ... with this correlation time (Sensors 2020)
    gps_white_m: 0.1          # white GPS noise on GPS_RAW_INT only
    gps_vel_sigma_m_s: 0.05   # GPS velocity noise (MAX-M8Q spec)
    heading_bias_deg: 1.0     # compass bias (HMC5883L class)
    heading_white_deg: 0.5    # compass white noise
  autopilot:                  # boot values of Rover parameters (a GCS may PARAM_SET them)
    wp_speed_m_s: 2.0         # WP_SPEED firmware default (SITL's rover.parm says 5)
    wp_radius_m: 2.0          # WP_RADIUS firmware default (SITL's rover.parm says 3)
    cruise_speed_m_s: 2.0     # CRUISE_SPEED firmware default
    loit_radius_m: 2.0        # LOIT_RADIUS default: drift inside, drive back outside
    fs_gcs_enable: 0          # FS_GCS_ENABLE firmware default (off); set 1 to test the GCS failsafe
    fs_gcs_timeout_s: 5.0     # FS_GCS_TIMEOUT default
    fs_timeout_s: 1.5         # FS_TIMEOUT default: the failsafe must persist this long
    fs_action: 2              # FS_ACTION default: Hold
    gcs_sysid: 255            # SYSID_MYGCS default: only heartbeats from this sysid feed the GCS failsafe
    stream_rate_hz: 1         # SRn_* default for every stream group (Rover)
    position_ready_s: 0.0     # boot time without a position estimate (real SITL: ~10-30 s)

colregs:
  # Other vessels (a scenario's vessels: offline, the autopilot's AIS_VESSEL in the service),
  # avoided by the rules of the road, COLREGs rules 13-17 (usv_guidance/planner/traffic/colregs.py).
  min_cpa_m: 50.0             # passing distance: a CPA below this is a risk of collision, m
  horizon_s: 120.0            # an encounter starts when its TCPA is within this, s
  head_on_deg: 10.0           # rule 14: reciprocal courses, the other ahead, within this, deg
  stand_on_act_tcpa_s: 45.0   # rule 17(a)(ii): the stand-on vessel acts at this TCPA if the other has not
  last_moment_tcpa_s: 20.0    # rule 17(b): below this TCPA the stand-on vessel acts anyway, s
  altered_deg: 10.0           # a course change this large counts as the other vessel acting, deg
  cpa_margin: 1.2             # the planner aims for this multiple of min_cpa_m
  probe_deg: 5.0              # direction candidates are this far apart, deg
  max_alteration_deg: 90.0    # largest alteration from the desired course considered, deg
  ais_rate_hz: 5.0            # AIS_VESSEL asked of the autopilot per second (one vessel each); 0 = off
  contact_timeout_s: 60.0     # an AIS contact silent this long is dropped (AP_AIS re-sends every 30 s), s

boat:
  # The boat against an ENC chart's depths (S-57 cells in charts:, usv_guidance/scenario/enc.py,
  # docs/charts.md): water shallower than draft_m + safety_depth_m is no-go, as land is.
  draft_m: 0.5                # the hull's draft, m
  safety_depth_m: 0.5         # water wanted under the keel besides, m (so 1.0 m of water in all)
  danger_radius_m: 10.0       # berth round a charted rock, wreck, obstruction or shallow sounding, m
                              # (an ENC position is good to a few metres; the planner adds its margin)
