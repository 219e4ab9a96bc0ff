<!--
  One LbCS car (lbcs-math.md eq. (1), mujoco-notes.md "The car model").

  Template at nominal sizes: L = 1.6 (length), l = 1.2 (width), P = 1.6 (wheelbase), total mass
  1.0, wheel radius 0.1. lbcs_mujoco.model.load_car_spec rescales it per car with MjSpec and
  deletes the front axle that was not chosen: the template carries BOTH front axles, the ball
  casters (front_wheels: caster, the default, matches eq. (1)) and the steered wheels
  (front_wheels: steered). Opened as is it stands on six wheels.

  Frames: the chassis body origin is the protective-disk centre at axle height, x = heading.
  The rear axle is L/2 behind it (x = -0.8), the front axle at x = -L/2 + P (x = 0.8).
  The whole car's centre of mass is at the origin (the chassis inertial pos compensates the
  wheels when P < L). Units: SI, radians.

  Actuators: ctrl is the force / torque itself (gain 1, unlimited).
    drive  force along the chassis x axis at the rear-axle midpoint (site rear_axle)
    steer  torque about the vertical through the centre (site centre)
    steer_left / steer_right  position servos on the steering hinges (steered front only)
-->
<mujoco model="lbcs_car">
  <compiler angle="radian" autolimits="true" inertiafromgeom="auto"/>

  <default>
    <default class="car">
      <default class="chassis">
        <geom type="box" size="0.8 0.6 0.1" pos="0 0 0.1" contype="4" conaffinity="6" condim="3"
          rgba="0.85 0.25 0.2 1"/>
        <site group="3" rgba="1 1 0 1" size="0.03"/>
      </default>
      <default class="wheel">
        <joint type="hinge" axis="0 1 0" armature="1e-4" damping="0"/>
        <geom type="ellipsoid" size="0.1 0.04 0.1" mass="0.025" contype="0" conaffinity="1"
          condim="3" friction="1 0.005 0.0001" rgba="0.15 0.15 0.15 1"/>
      </default>
      <default class="caster">
        <joint type="ball" armature="1e-4" damping="0"/>
        <geom type="sphere" size="0.1" mass="0.025" contype="0" conaffinity="1" condim="3"
          friction="1 0.005 0.0001" rgba="0.3 0.3 0.35 1"/>
      </default>
      <default class="steer">
        <joint type="hinge" axis="0 0 1" range="-1.5 1.5" armature="1e-3" damping="0"/>
        <position kp="5" kv="0.2" ctrlrange="-1.5 1.5"/>
      </default>
      <default class="motor">
        <general gaintype="fixed" gainprm="1" biastype="none" ctrllimited="false"/>
      </default>
    </default>
  </default>

  <worldbody>
    <body name="chassis" childclass="car" pos="0 0 0.1">
      <freejoint name="free"/>
      <!-- Box of mass 0.9 (= 1.0 minus four 0.025 kg wheels), centre of mass at the origin. -->
      <inertial pos="0 0 0" mass="0.9" diaginertia="0.111 0.195 0.3"/>
      <geom name="chassis" class="chassis"/>
      <site name="centre" class="chassis" pos="0 0 0"/>
      <site name="rear_axle" class="chassis" pos="-0.8 0 0"/>

      <body name="rear_left_wheel" pos="-0.8 0.56 0">
        <joint name="rear_left_roll" class="wheel"/>
        <geom name="rear_left_wheel" class="wheel"/>
      </body>
      <body name="rear_right_wheel" pos="-0.8 -0.56 0">
        <joint name="rear_right_roll" class="wheel"/>
        <geom name="rear_right_wheel" class="wheel"/>
      </body>

      <!-- front_wheels: caster (free ball casters: only the rear axle resists side slip) -->
      <body name="front_left_caster" pos="0.8 0.56 0">
        <joint name="front_left_ball" class="caster"/>
        <geom name="front_left_caster" class="caster"/>
      </body>
      <body name="front_right_caster" pos="0.8 -0.56 0">
        <joint name="front_right_ball" class="caster"/>
        <geom name="front_right_caster" class="caster"/>
      </body>

      <!-- front_wheels: steered (steering hinge about z, then rolling hinge about the new y) -->
      <body name="front_left_wheel" pos="0.8 0.56 0">
        <joint name="front_left_steer" class="steer"/>
        <joint name="front_left_roll" class="wheel"/>
        <geom name="front_left_wheel" class="wheel"/>
      </body>
      <body name="front_right_wheel" pos="0.8 -0.56 0">
        <joint name="front_right_steer" class="steer"/>
        <joint name="front_right_roll" class="wheel"/>
        <geom name="front_right_wheel" class="wheel"/>
      </body>
    </body>
  </worldbody>

  <actuator>
    <general name="drive" class="motor" site="rear_axle" gear="1 0 0 0 0 0"/>
    <general name="steer" class="motor" site="centre" gear="0 0 0 0 0 1"/>
    <position name="steer_left" class="steer" joint="front_left_steer"/>
    <position name="steer_right" class="steer" joint="front_right_steer"/>
  </actuator>
</mujoco>
