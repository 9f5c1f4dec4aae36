<!-- Sagittal-plane human walker (7 segments, 9 degrees of freedom).
     Geometry here is the nominal subject (1.794 m, 72.2 kg, the seed's mean); sim/body.py rescales
     lengths, masses, centres of mass and inertias per subject from Winter's anthropometric table,
     so the numbers below only set the topology, joint axes and contact layout.
     Sign conventions: hips and ankles rotate about -y so that hip flexion and ankle
     dorsiflexion are positive; knees about +y so that knee flexion is positive; the root pitch
     about +y so that a forward lean of the trunk is positive. -->
<mujoco model="bilo_walker">
  <compiler angle="degree" inertiafromgeom="false" autolimits="true"/>
  <!-- 2 ms with Newton and implicitfast: quiet standing settles (tests/sim/test_body.py) and the
       walk runs at over 60x real time; 1 ms walked the same gait at under 50x. Soft contact
       (solref 10 ms, at least five steps) is closer to a shoe sole than a stiff one. -->
  <option timestep="0.002" integrator="implicitfast" solver="Newton" iterations="20"
          ls_iterations="10" cone="pyramidal">
    <flag energy="disable"/>
  </option>
  <size memory="1M"/>

  <default>
    <joint damping="0.5" armature="0.01" limited="true"/>
    <geom contype="0" conaffinity="0" rgba="0.75 0.6 0.5 1"/>
    <default class="foot_contact">
      <geom type="sphere" size="0.02" contype="1" conaffinity="0" condim="3" friction="1.0"
            solref="0.01 1" solimp="0.9 0.95 0.001" rgba="0.2 0.2 0.8 1"/>
    </default>
    <!-- A general actuator with an affine bias is a PD law evaluated inside mj_step:
         force = ctrl - kp*q - kd*qdot, ctrl = kp*q_ref + feedforward. Its gains and force range
         are set per subject in sim/body.py. -->
    <default class="joint_actuator">
      <general gaintype="fixed" gainprm="1" biastype="affine" biasprm="0 0 0"
               forcelimited="true" forcerange="-100 100" ctrllimited="false"/>
    </default>
  </default>

  <worldbody>
    <geom name="floor" type="plane" size="0 0 1" contype="0" conaffinity="1" condim="3"
          friction="1.0" rgba="0.5 0.5 0.5 1"/>
    <light pos="0 0 3" dir="0 0 -1"/>
    <!-- Root frame at the hip joint centre. -->
    <body name="pelvis" pos="0 0 0.951">
      <joint name="root_x" type="slide" axis="1 0 0" limited="false" damping="0" armature="0"/>
      <joint name="root_z" type="slide" axis="0 0 1" limited="false" damping="0" armature="0"/>
      <joint name="root_pitch" type="hinge" axis="0 1 0" limited="false" damping="0"
             armature="0"/>
      <body name="torso">
        <inertial pos="0 0 0.32" mass="48.95" diaginertia="3.2 3.2 0.5"/>
        <geom name="torso" type="capsule" fromto="0 0 0.05 0 0 0.517" size="0.12"/>
        <geom name="head" type="sphere" pos="0 0 0.65" size="0.1"/>
        <site name="torso_imu" pos="0 0 0.3"/>
      </body>
      <body name="thigh_r">
        <joint name="hip_r" type="hinge" axis="0 -1 0" range="-30 120"/>
        <inertial pos="0 0 -0.19" mass="7.22" diaginertia="0.13 0.13 0.02"/>
        <geom name="thigh_r" type="capsule" fromto="0 0 0 0 0 -0.44" size="0.06"/>
        <body name="shank_r" pos="0 0 -0.44">
          <joint name="knee_r" type="hinge" axis="0 1 0" range="0 140"/>
          <inertial pos="0 0 -0.19" mass="3.36" diaginertia="0.05 0.05 0.005"/>
          <geom name="shank_r" type="capsule" fromto="0 0 0 0 0 -0.441" size="0.045"/>
          <!-- Attachment points for the ankle exoskeleton's tendon (issue 4): top-rear of the
               shank and the back of the heel. When the device is worn, sim/body.py
               add_exoskeleton adds its masses, the tendon between these sites and its
               tension-only actuator. -->
          <site name="exo_shank_r" pos="-0.08 0 -0.05"/>
          <body name="foot_r" pos="0 0 -0.441">
            <joint name="ankle_r" type="hinge" axis="0 -1 0" range="-50 30"/>
            <inertial pos="0.05 0 -0.03" mass="1.05" diaginertia="0.004 0.004 0.001"/>
            <geom name="foot_r" type="capsule" fromto="-0.05 0 -0.05 0.18 0 -0.05" size="0.02"/>
            <geom name="heel_r" class="foot_contact" pos="-0.05 0 -0.05"/>
            <geom name="toe_r" class="foot_contact" pos="0.15 0 -0.05"/>
            <site name="exo_heel_r" pos="-0.06 0 -0.02"/>
          </body>
        </body>
      </body>
      <body name="thigh_l">
        <joint name="hip_l" type="hinge" axis="0 -1 0" range="-30 120"/>
        <inertial pos="0 0 -0.19" mass="7.22" diaginertia="0.13 0.13 0.02"/>
        <geom name="thigh_l" type="capsule" fromto="0 0 0 0 0 -0.44" size="0.06"/>
        <body name="shank_l" pos="0 0 -0.44">
          <joint name="knee_l" type="hinge" axis="0 1 0" range="0 140"/>
          <inertial pos="0 0 -0.19" mass="3.36" diaginertia="0.05 0.05 0.005"/>
          <geom name="shank_l" type="capsule" fromto="0 0 0 0 0 -0.441" size="0.045"/>
          <site name="exo_shank_l" pos="-0.08 0 -0.05"/>
          <body name="foot_l" pos="0 0 -0.441">
            <joint name="ankle_l" type="hinge" axis="0 -1 0" range="-50 30"/>
            <inertial pos="0.05 0 -0.03" mass="1.05" diaginertia="0.004 0.004 0.001"/>
            <geom name="foot_l" type="capsule" fromto="-0.05 0 -0.05 0.18 0 -0.05" size="0.02"/>
            <geom name="heel_l" class="foot_contact" pos="-0.05 0 -0.05"/>
            <geom name="toe_l" class="foot_contact" pos="0.15 0 -0.05"/>
            <site name="exo_heel_l" pos="-0.06 0 -0.02"/>
          </body>
        </body>
      </body>
    </body>
  </worldbody>

  <actuator>
    <general name="hip_r" joint="hip_r" class="joint_actuator"/>
    <general name="knee_r" joint="knee_r" class="joint_actuator"/>
    <general name="ankle_r" joint="ankle_r" class="joint_actuator"/>
    <general name="hip_l" joint="hip_l" class="joint_actuator"/>
    <general name="knee_l" joint="knee_l" class="joint_actuator"/>
    <general name="ankle_l" joint="ankle_l" class="joint_actuator"/>
  </actuator>

  <sensor>
    <!-- The split-belt treadmill's force plates: net contact force between each foot and the
         floor, summed over the foot's contacts inside mj_step. -->
    <contact name="grf_r" subtree1="foot_r" geom2="floor" data="force" reduce="netforce"/>
    <contact name="grf_l" subtree1="foot_l" geom2="floor" data="force" reduce="netforce"/>
  </sensor>
</mujoco>
