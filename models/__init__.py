"""The MJCF templates (car.xml), shipped as package data: see lbcs_mujoco.resources."""
