"""What a run's report says and shows (docs/outputs.md).

    summary        report.json, its claims and the console summary
    numerics       the report's numerics section and the convergence check
    outcomes       what a run came to (the outcome studies count)
    failure_kinds  why a car missed its target
    plots          the PNG figures
    video          the MP4
    scene_markers  what is drawn over the MuJoCo scene (video and viewer)
    pages          report.html and index.html
"""
