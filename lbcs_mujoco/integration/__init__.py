"""How a control period is integrated (docs/numerics.md, "The methods").

    stepper          the interface every stepper of a run implements (numpy and compiled)
    runge_kutta      the methods as tableaux: RungeKutta applies one, RK4 and Dopri5 are the data
    dopri5           the Dormand-Prince period and its step-size rule
    dopri5_steppers  dopri5's step control and the three ODEs of a run under it (numpy)
    rk4              RK4's step control (halving at a domain exit or a rise of L), its steppers
"""
