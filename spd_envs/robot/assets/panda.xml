<!--
  Franka Emika Panda, 7 joints, no hand, without meshes.

  Kinematic and inertial parameters from MuJoCo Menagerie's
  franka_emika_panda/panda_nohand.xml (Copyright DeepMind Technologies Limited,
  Apache License 2.0, https://github.com/google-deepmind/mujoco_menagerie):
  link frames (Franka's modified Denavit-Hartenberg table), identified inertials
  (16.69 kg in all), joint ranges, joint damping 1 N m s/rad and armature
  0.1 kg m^2, the implicit integrator (here with a 1 ms step: the arm's
  1 kHz torque control rate). Written for spd-dmp without the meshes
  (which carry no dynamics: every body has an explicit inertial, so the mass
  matrix and bias forces are those of the published model) and with torque
  motors in place of Menagerie's position servos, limited to the arm's torque
  limits (87 N m for joints 1 to 4, 12 N m for joints 5 to 7).

  Additions: capsules between the joint origins for rendering only (group 2,
  no collisions, no mass), the flange site "attachment_site" as published and a
  tool tip site "tip" 0.1 m further along the flange axis.

  Each link frame i is placed in frame i-1 by Rot_x(alpha) Trans_x(a) Trans_z(d):
  pos = (a, -d sin(alpha), d cos(alpha)), euler = (alpha, 0, 0).
-->
<mujoco model="panda_meshfree">
  <compiler angle="radian" autolimits="true"/>

  <option timestep="0.001" integrator="implicit"/>

  <default>
    <default class="panda">
      <joint type="hinge" axis="0 0 1" armature="0.1" damping="1" range="-2.8973 2.8973"/>
      <motor ctrlrange="-87 87"/>
      <geom type="capsule" size="0.045" contype="0" conaffinity="0" group="2"
          rgba="0.92 0.92 0.93 1"/>
      <site size="0.005" rgba="0.8 0.2 0.2 1" group="4"/>
    </default>
  </default>

  <worldbody>
    <body name="link0" childclass="panda">
      <inertial mass="0.629769" pos="-0.041018 -0.00014 0.049974"
          fullinertia="0.00315 0.00388 0.004285 8.2904e-7 0.00015 8.2299e-6"/>
      <geom fromto="0 0 0 0 0 0.2" size="0.06"/>
      <body name="link1" pos="0 0 0.333">
        <inertial mass="4.970684" pos="0.003875 0.002081 -0.04762"
            fullinertia="0.70337 0.70661 0.009117 -0.000139 0.006772 0.019169"/>
        <joint name="joint1"/>
        <geom fromto="0 0 -0.13 0 0 0"/>
        <body name="link2" euler="-1.5707963267948966 0 0">
          <inertial mass="0.646926" pos="-0.003141 -0.02872 0.003495"
              fullinertia="0.007962 0.02811 0.025995 -0.003925 0.010254 0.000704"/>
          <joint name="joint2" range="-1.7628 1.7628"/>
          <geom fromto="0 0 0 0 -0.19 0"/>
          <body name="link3" pos="0 -0.316 0" euler="1.5707963267948966 0 0">
            <inertial mass="3.228604" pos="0.027518 0.039252 -0.066502"
                fullinertia="0.037242 0.036155 0.01083 -0.004761 -0.011396 -0.012805"/>
            <joint name="joint3"/>
            <geom fromto="0 0 -0.12 0.0825 0 0" size="0.04"/>
            <body name="link4" pos="0.0825 0 0" euler="1.5707963267948966 0 0">
              <inertial mass="3.587895" pos="-0.05317 0.104419 0.027454"
                  fullinertia="0.025853 0.019552 0.028323 0.007796 -0.001332 0.008641"/>
              <joint name="joint4" range="-3.0718 -0.0698"/>
              <geom fromto="0 0 0 -0.0825 0.1 0" size="0.04"/>
              <body name="link5" pos="-0.0825 0.384 0" euler="-1.5707963267948966 0 0">
                <inertial mass="1.225946" pos="-0.011953 0.041065 -0.038437"
                    fullinertia="0.035549 0.029474 0.008627 -0.002117 -0.004037 0.000229"/>
                <joint name="joint5" range="-2.8973 2.8973"/>
                <geom fromto="0 0 -0.26 0 0 -0.02" size="0.04"/>
                <body name="link6" euler="1.5707963267948966 0 0">
                  <inertial mass="1.666555" pos="0.060149 -0.014117 -0.010517"
                      fullinertia="0.001964 0.004354 0.005433 0.000109 -0.001158 0.000341"/>
                  <joint name="joint6" range="-0.0175 3.7525"/>
                  <geom fromto="0 0 0 0.088 0 0" size="0.04"/>
                  <body name="link7" pos="0.088 0 0" euler="1.5707963267948966 0 0">
                    <inertial mass="0.735522" pos="0.010517 -0.004252 0.061597"
                        fullinertia="0.012516 0.010027 0.004815 -0.000428 -0.001196 -0.000741"/>
                    <joint name="joint7"/>
                    <geom fromto="0 0 0 0 0 0.107" size="0.035"/>
                    <site name="attachment_site" pos="0 0 0.107" quat="0.3826834 0 0 0.9238795"/>
                    <site name="tip" pos="0 0 0.207" quat="0.3826834 0 0 0.9238795"/>
                  </body>
                </body>
              </body>
            </body>
          </body>
        </body>
      </body>
    </body>
  </worldbody>

  <actuator>
    <motor class="panda" name="actuator1" joint="joint1"/>
    <motor class="panda" name="actuator2" joint="joint2"/>
    <motor class="panda" name="actuator3" joint="joint3"/>
    <motor class="panda" name="actuator4" joint="joint4"/>
    <motor class="panda" name="actuator5" joint="joint5" ctrlrange="-12 12"/>
    <motor class="panda" name="actuator6" joint="joint6" ctrlrange="-12 12"/>
    <motor class="panda" name="actuator7" joint="joint7" ctrlrange="-12 12"/>
  </actuator>

  <keyframe>
    <key name="home" qpos="0 0 0 -1.57079 0 1.57079 -0.7853"/>
  </keyframe>
</mujoco>
