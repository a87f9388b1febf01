<!--
  jaxwaiter stand-in for a Staubli RX160-class arm (the paper's RX130L model is not public).

  PUBLISHED (robot-rx160.md, read from the ROS-Industrial RX160 description as facts):
    joint origins, axes, ranges, maximum speeds and torques; link masses, centres of mass and
    inertias. At q = 0 the arm points straight up ("candle").
    Caveat kept as published: link_5 (0.548 kg) and link_6 (0.038 kg) look too light for a real
    wrist (CAD shells); replace them with identified values for a real robot.

  ASSUMED (not published; each with a one-line reason; replace with identified values):
    damping (viscous friction, N m s/rad)   12 12 6 1.5 1.5 0.8
      reason: order of the identified viscous friction of 100-kg-class arms at the link side.
    frictionloss (Coulomb friction, N m)     20 20 10 3 3 1.5
      reason: a few percent of the rated torque, typical for harmonic/cycloid gear trains.
    armature (rotor inertia at the link, kg m^2)  1.2 1.2 0.4 0.06 0.06 0.03
      reason: motor inertia (~1e-4 kg m^2) times gear ratio squared (~100-120) on J1-J3, less on the wrist.
    jaxwaiter_qdd_max (rad/s^2)    20 20 25 40 40 60
      reason: realistic for the class, and high enough that the cups' friction, not joint 1,
      limits the paper's base rotation (docs/formulation.md, the paper's experiment).
    jaxwaiter_qddd_max (rad/s^3)   200 200 250 400 400 600
      reason: ten times the acceleration limits per second: smooth but not the deciding limit.
    tray: 1.5 kg aluminium plate with adapter, 0.32 m x 0.26 m x 15 mm, its top surface 25 mm
      above the flange (the z = 0.025 m of the paper's cup positions), offset 0.12 m along the
      flange x axis so that the paper's cups at x = 0.185 m stand on it.
      reason: the paper's tray is not specified beyond the cup positions.
-->
<mujoco model="rx160_standin">
  <compiler angle="radian" autolimits="true"/>
  <option gravity="0 0 -9.81" timestep="0.001"/>

  <custom>
    <numeric name="jaxwaiter_qd_max" data="3.490659 3.490659 4.450590 5.497787 6.283185 15.184364"/>
    <numeric name="jaxwaiter_qdd_max" data="20 20 25 40 40 60"/>
    <numeric name="jaxwaiter_qddd_max" data="200 200 250 400 400 600"/>
  </custom>

  <default>
    <geom contype="0" conaffinity="0" rgba="0.9 0.6 0.2 1"/>
  </default>

  <worldbody>
    <body name="base_link" pos="0 0 0">
      <inertial pos="0.007579 0.000017 0.180670" mass="23.085357"
                fullinertia="0.343576 0.336217 0.334050 -0.000062 -0.002079 -0.000014"/>
      <geom type="cylinder" size="0.16 0.25" pos="0 0 0.25" rgba="0.3 0.3 0.3 1"/>
      <body name="link_1" pos="0 0 0.55">
        <joint name="joint_1" type="hinge" axis="0 0 1" range="-2.792527 2.792527"
               actuatorfrcrange="-692 692" damping="12" frictionloss="20" armature="1.2"/>
        <inertial pos="0.085479 -0.002547 -0.040488" mass="45.357763"
                  fullinertia="0.839141 1.030146 1.064698 0.022637 0.162457 0.027416"/>
        <geom type="capsule" fromto="0 0 -0.1 0.15 0 0" size="0.12"/>
        <body name="link_2" pos="0.15 0 0">
          <joint name="joint_2" type="hinge" axis="0 1 0" range="-2.399828 2.399828"
                 actuatorfrcrange="-574 574" damping="12" frictionloss="20" armature="1.2"/>
          <inertial pos="-0.000002 0.264164 0.347704" mass="51.266495"
                    fullinertia="5.272800 5.536809 0.486191 0.000010 0.000017 -0.008261"/>
          <geom type="capsule" fromto="0 0.25 0 0 0.25 0.825" size="0.1"/>
          <body name="link_3" pos="0 0 0.825">
            <joint name="joint_3" type="hinge" axis="0 1 0" range="-2.617994 2.617994"
                   actuatorfrcrange="-242 242" damping="6" frictionloss="10" armature="0.4"/>
            <inertial pos="-0.000255 0.016478 -0.003819" mass="19.754401"
                      fullinertia="0.249388 0.211780 0.238488 -0.004901 0.004825 0.000574"/>
            <geom type="capsule" fromto="0 0 0 0 0 0.3" size="0.09"/>
            <body name="link_4" pos="0 0 0">
              <joint name="joint_4" type="hinge" axis="0 0 1" range="-4.712389 4.712389"
                     actuatorfrcrange="-58 58" damping="1.5" frictionloss="3" armature="0.06"/>
              <inertial pos="-0.015515 0.000164 0.340348" mass="15.287896"
                        fullinertia="0.331593 0.320895 0.086557 0.000055 -0.010688 0.000058"/>
              <geom type="capsule" fromto="0 0 0.3 0 0 0.6" size="0.07"/>
              <body name="link_5" pos="0 0 0.625">
                <joint name="joint_5" type="hinge" axis="0 1 0" range="-1.832596 2.094395"
                       actuatorfrcrange="-29 29" damping="1.5" frictionloss="3" armature="0.06"/>
                <inertial pos="0 -0.000347 0.023671" mass="0.548088"
                          fullinertia="0.000876 0.000889 0.000412 0 0 0.000005"/>
                <geom type="capsule" fromto="0 -0.06 0 0 0.06 0" size="0.06"/>
                <body name="link_6" pos="0 0 0.11">
                  <joint name="joint_6" type="hinge" axis="0 0 1" range="-4.712389 4.712389"
                         actuatorfrcrange="-29 29" damping="0.8" frictionloss="1.5" armature="0.03"/>
                  <inertial pos="-0.000245 0 -0.007626" mass="0.038484"
                            fullinertia="0.000011 0.000011 0.000021 0 0 0"/>
                  <geom type="cylinder" size="0.04 0.005" pos="0 0 -0.005"/>
                  <!-- ASSUMED tray, see the header: frame on the top surface, z = tray normal -->
                  <body name="tray" pos="0 0 0.025">
                    <inertial pos="0.12 0 -0.0075" mass="1.5"
                              diaginertia="0.008478 0.012828 0.021250"/>
                    <geom name="tray_plate" type="box" size="0.16 0.13 0.0075" pos="0.12 0 -0.0075"
                          rgba="0.7 0.7 0.75 1"/>
                  </body>
                </body>
              </body>
            </body>
          </body>
        </body>
      </body>
    </body>
  </worldbody>
</mujoco>
