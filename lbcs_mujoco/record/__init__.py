"""What a run records (docs/outputs.md, "report.json" and "trajectory.npz").

    monitor     the per-control-step safety checks shared by both backends
    trajectory  the recorded arrays
    run_result  what a backend hands back at the end
"""
