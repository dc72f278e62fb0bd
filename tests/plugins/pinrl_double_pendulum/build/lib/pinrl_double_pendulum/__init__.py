"""A third-party pinrl plugin: example-robot-data's double pendulum and a PD learner."""
