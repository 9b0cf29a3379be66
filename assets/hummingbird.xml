<!--
  AscTec Hummingbird for QuadTrack: the larger research quadrotor (vehicle="hummingbird").
  Same convention as quadrotor.xml (docs/env.md, "Vehicles"): one free body "quadrotor" with the
  centre of mass at its origin, four <motor> actuators rotor0..rotor3 on sites in the X layout
  (rotor0 +x+y, rotor1 +x-y, rotor2 -x-y, rotor3 -x+y), gear "0 0 1 0 0 +-c", ctrlrange "0 F_MAX".
  Constants: ETH ASL's RotorS model of the Hummingbird, rotors_description/urdf/hummingbird.xacro
  (github.com/ethz-asl/rotors_simulator; values "taken from Novel Dynamic Inversion Architecture
  Design for Quadrocopter Control" by Jian Wang et al.), the same numbers OmniDrones ships in
  omni_drones/robots/assets/usd/hummingbird.yaml (github.com/btx0424/OmniDrones):
  - mass 0.716 kg: body 0.68 kg + 4 rotors x 0.009 kg (xacro mass, mass_rotor; OmniDrones mass 0.716).
  - inertia diag(0.007, 0.007, 0.012) kg m^2 (xacro body_inertia; OmniDrones inertia).
  - arm 0.17 m (xacro arm_length). RotorS flies it in "+" layout (rotors on the x and y axes);
    here the body frame is turned 45 deg about z so the rotors sit in the X layout at
    0.17 / sqrt(2) = 0.1202 m on x and y. The inertia is symmetric in x and y, so it is unchanged.
  - rotor limit: motor_constant 8.54858e-6 N/(rad/s)^2 x max_rot_velocity 838 rad/s squared
    = 6.0032 N per rotor (24.01 N in all, thrust-to-weight 3.42).
  - yaw-torque coefficient: moment_constant 0.016 m (N m of reaction torque per N of thrust;
    OmniDrones moment_constants 1.3678e-7 / force_constants 8.54858e-6 = 0.016).
  - motor time constant: time_constant_up 0.0125 s, time_constant_down 0.025 s. QuadTrack's
    rotors respond at once on every vehicle (as on the Crazyflie default); the motor lag enters
    only through domain randomisation's motor_tau (docs/env.md).
  RotorPy (github.com/spencerfolk/rotorpy, rotorpy/vehicles/hummingbird_params.py) identifies a
  lighter variant (0.5 kg, 1500 rad/s limit, thrust-to-weight 10.2); QuadTrack uses the RotorS /
  OmniDrones numbers, whose thrust-to-weight is that of the flying vehicle with its battery.
  Contacts and constraints are disabled as in quadrotor.xml.
-->
<mujoco model="quadtrack_hummingbird">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="0.005" integrator="Euler" gravity="0 0 -9.81">
    <flag contact="disable" constraint="disable" energy="disable"/>
  </option>

  <visual>
    <headlight ambient="0.45 0.45 0.45" diffuse="0.6 0.6 0.6" specular="0.1 0.1 0.1"/>
    <global offwidth="960" offheight="720"/>
  </visual>

  <asset>
    <texture name="sky" type="skybox" builtin="gradient" rgb1="0.55 0.7 0.9" rgb2="0.95 0.97 1" width="256" height="256"/>
    <texture name="grid" type="2d" builtin="checker" rgb1="0.85 0.85 0.85" rgb2="0.7 0.7 0.74" width="512" height="512"/>
    <material name="grid" texture="grid" texrepeat="12 12" reflectance="0.05"/>
    <material name="frame" rgba="0.15 0.15 0.18 1"/>
    <material name="prop_cw" rgba="0.85 0.25 0.2 0.8"/>
    <material name="prop_ccw" rgba="0.2 0.45 0.85 0.8"/>
  </asset>

  <worldbody>
    <light pos="0 0 6" dir="0 0 -1" directional="true"/>
    <geom name="floor" type="plane" size="6 6 0.05" material="grid" contype="0" conaffinity="0"/>
    <body name="quadrotor" pos="0 0 1">
      <freejoint name="root"/>
      <inertial pos="0 0 0" mass="0.716" diaginertia="0.007 0.007 0.012"/>
      <geom name="hull" type="box" size="0.05 0.05 0.03" material="frame" contype="0" conaffinity="0" mass="0"/>
      <geom name="arm_a" type="capsule" fromto="-0.1202 -0.1202 0 0.1202 0.1202 0" size="0.008" material="frame" contype="0" conaffinity="0" mass="0"/>
      <geom name="arm_b" type="capsule" fromto="-0.1202 0.1202 0 0.1202 -0.1202 0" size="0.008" material="frame" contype="0" conaffinity="0" mass="0"/>
      <geom name="prop0" type="cylinder" pos="0.1202 0.1202 0.01" size="0.1 0.002" material="prop_ccw" contype="0" conaffinity="0" mass="0"/>
      <geom name="prop1" type="cylinder" pos="0.1202 -0.1202 0.01" size="0.1 0.002" material="prop_cw" contype="0" conaffinity="0" mass="0"/>
      <geom name="prop2" type="cylinder" pos="-0.1202 -0.1202 0.01" size="0.1 0.002" material="prop_ccw" contype="0" conaffinity="0" mass="0"/>
      <geom name="prop3" type="cylinder" pos="-0.1202 0.1202 0.01" size="0.1 0.002" material="prop_cw" contype="0" conaffinity="0" mass="0"/>
      <site name="rotor0" pos="0.1202 0.1202 0"/>
      <site name="rotor1" pos="0.1202 -0.1202 0"/>
      <site name="rotor2" pos="-0.1202 -0.1202 0"/>
      <site name="rotor3" pos="-0.1202 0.1202 0"/>
    </body>
  </worldbody>

  <actuator>
    <motor name="rotor0" site="rotor0" gear="0 0 1 0 0 0.016" ctrlrange="0 6.0032"/>
    <motor name="rotor1" site="rotor1" gear="0 0 1 0 0 -0.016" ctrlrange="0 6.0032"/>
    <motor name="rotor2" site="rotor2" gear="0 0 1 0 0 0.016" ctrlrange="0 6.0032"/>
    <motor name="rotor3" site="rotor3" gear="0 0 1 0 0 -0.016" ctrlrange="0 6.0032"/>
  </actuator>
</mujoco>
