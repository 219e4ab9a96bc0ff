"""The two backends' physics behind one interface (`base.Physics`; docs/model.md).

    base            the interface Simulation drives
    ode             the ideal backend: eq. (1) + (3)
    mujoco_physics  the MuJoCo backend: readout, contacts, the boids' steps between physics steps
    scene           the MuJoCo scene from models/car.xml with MjSpec
    actuation       sigma -> MuJoCo actuators (plain, inverse-dynamics, ackermann)
    contact_gate    boids out of every car's reach leave MuJoCo's broad phase
    faults          the fault injector: noise, delay line
    gl              the offscreen OpenGL backend, chosen before mujoco is imported
"""
