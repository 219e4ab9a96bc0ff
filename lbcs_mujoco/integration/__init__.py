"""How a control period is integrated (docs/numerics.md, "The methods").

    dopri5           the Dormand-Prince 5(4) tableau and its step-size rule
    dopri5_steppers  the three ODEs of a run under dopri5 (numpy)
    rk4              fixed-step RK4 that halves a step at a domain exit or a rise of L
    steppers         the steppers a run uses, by `integration.method` and `controller.engine`
"""
