"""Studies: many runs of scenarios as parts that every study shares.

    grid     key-path edits (`--vary`), seeds, seeded swarm regeneration and start jitter
    runs     one run of a raw scenario dict -> its metric cells; the folders of kept runs
    store    the resumable, fsynced CSV of rows keyed by their identity; the spec fingerprint
    engines  where tasks run: a local process pool or Ray (task dicts -> row dicts)
    batch    the missing tasks of a store run through an engine, with a progress bar
    stats    success rates with Wilson intervals, quantiles, the summary of a group of rows
    plots    rates with their intervals against a level, histograms
    command  what every study command does around its batch (errors, folder, signals)
    index_page  index.html: the summary, failures by kind, a link to every kept run
    sweep    the `sweep` study: one scenario, a grid of --vary edits times many seeds
    compare  controllers side by side: scenarios x controllers x seeds
    robustness  success against fault levels, one fault at a time, per controller

Nothing here knows another study's rows: a study names its identity columns (the sweep:
point, seed) and its tasks, and the parts run, store and summarise them.
"""
