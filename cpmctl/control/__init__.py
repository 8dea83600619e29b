"""Controllers: the TFL path follower (:mod:`.tfl`), outer loops (:mod:`.outer`), the PID baseline
(:mod:`.pid`), their array layouts (:mod:`.layout`), gain checks (:mod:`.gains`), a NumPy
reference (:mod:`.reference`) and Python holders (:mod:`.runner`)."""
