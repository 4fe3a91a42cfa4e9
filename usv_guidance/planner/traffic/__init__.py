"""Other vessels: their tracks and CPA (:mod:`.tracks`), the rules of the road (:mod:`.colregs`),
planners that avoid them (:mod:`.avoidance`) and the offline run among them (:mod:`.run`)."""
