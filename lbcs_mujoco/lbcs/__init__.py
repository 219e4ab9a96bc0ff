"""The LbCS field in numpy, the readable reference (docs/math.md).

    field       L, its exact gradient, the cars' laws (exact and paper modes), the boids' law
    options     the LbCS options beyond the paper (`controller.params` of the `lbcs` kind)
    cutoff      the smooth boid-boid cut-off
    kinematics  the steering angle a real car needs
"""
