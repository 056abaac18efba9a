# The hardware profile with the controller's state estimation and delay compensation: the
# joint velocity (and a lumped disturbance) estimated by the model-based observer from the
# encoder and the torques sent, and the state propagated over the known delay with the
# commands in flight (docs/hardware.md, "State estimation and delay compensation"). The loop
# itself (rate, delay, encoders, drives, plant step) is the hardware profile's.
profile: hardware
controller:
  estimator: {kind: observer, predict_delay: true}
