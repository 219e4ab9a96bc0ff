"""The user documentation (Markdown pages), shipped inside the package as lbcs_mujoco.docs so
`python -m lbcs_mujoco docs` can say where an installed copy's pages are."""
