"""The closed loop: composition (:mod:`.compose`), the loop written once (:mod:`.hot`), options, sensors, actuators."""
