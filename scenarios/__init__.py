"""The bundled scenario files (*.yaml, subfolders too), shipped as package data: see
lbcs_mujoco.resources."""
