<!-- Baxter-like right arm with a wide-stroke parallel gripper. Numbers and their sources:
     assets/baxter/README.md. Quaternions are the URDF joint rpy converted once (README). -->
<mujoco model="baxter_right_arm">
  <default>
    <default class="arm">
      <joint axis="0 0 1" damping="2" armature="0.05" limited="true"/>
      <geom type="capsule" contype="0" conaffinity="0" group="1" rgba="0.62 0.1 0.1 1" density="0"/>
      <position ctrllimited="true" forcelimited="true"/>
    </default>
    <!-- solmix 100: a finger's contact takes the finger's stiff solref whatever the object's
         material, so a light soft object resists the 20 N squeeze (MuJoCo's soft contacts
         scale with the bodies' masses: at 20 g a foam object let the fingers pass through).
         The probe's contact with an object is an explicit pair that envs/workcell.py sets
         from the object's material; its own stiff solref is for the table, so a press on
         the bare table measures the arm's own give (the rigid limit of a poke). -->
    <default class="finger">
      <joint type="slide" range="0 0.045" damping="5" armature="0.01" limited="true"/>
      <geom type="box" friction="1.5 0.02 0.001" condim="4" solref="0.004 1" solmix="100" rgba="0.2 0.2 0.22 1" density="0"/>
      <site type="box" group="4" rgba="0 1 0 0.3"/>
    </default>
  </default>

  <worldbody>
    <!-- right_arm_mount; envs places it on the pedestal (scene.xml) -->
    <body name="right_arm_mount" pos="-0.62 0 0.10" childclass="arm">
      <geom type="cylinder" size="0.07 0.03" pos="0 0 0.01" rgba="0.3 0.3 0.3 1"/>
      <body name="s0" pos="0.055695 0 0.011038" gravcomp="1">
        <inertial pos="0.01 0 0.13" mass="5.70" diaginertia="0.047 0.037 0.036"/>
        <joint name="s0" range="-1.70168 1.70168"/>
        <geom fromto="0 0 0 0.069 0 0.27035" size="0.06"/>
        <body name="s1" pos="0.069 0 0.27035" quat="0.707107 -0.707107 0 0" gravcomp="1">
          <inertial pos="0.01 0 0" mass="3.23" diaginertia="0.027 0.021 0.016"/>
          <joint name="s1" range="-2.147 1.047"/>
          <geom fromto="0 0 0 0.102 0 0" size="0.05"/>
          <body name="e0" pos="0.102 0 0" quat="0.5 0.5 0.5 0.5" gravcomp="1">
            <inertial pos="0 0 0.13" mass="4.31" diaginertia="0.027 0.027 0.009"/>
            <joint name="e0" range="-3.05418 3.05418"/>
            <geom fromto="0 0 0 0.069 0 0.26242" size="0.05"/>
            <body name="e1" pos="0.069 0 0.26242" quat="0.5 -0.5 -0.5 -0.5" gravcomp="1">
              <inertial pos="0.01 0 0" mass="2.07" diaginertia="0.011 0.009 0.005"/>
              <joint name="e1" range="-0.05 2.618"/>
              <geom fromto="0 0 0 0.10359 0 0" size="0.045"/>
              <body name="w0" pos="0.10359 0 0" quat="0.5 0.5 0.5 0.5" gravcomp="1">
                <inertial pos="0 0 0.13" mass="2.25" diaginertia="0.017 0.016 0.004"/>
                <joint name="w0" range="-3.059 3.059"/>
                <geom fromto="0 0 0 0.01 0 0.2707" size="0.04"/>
                <body name="w1" pos="0.01 0 0.2707" quat="0.5 -0.5 -0.5 -0.5" gravcomp="1">
                  <inertial pos="0.01 0 0" mass="1.61" diaginertia="0.007 0.006 0.003"/>
                  <joint name="w1" range="-1.5708 2.094"/>
                  <geom fromto="0 0 0 0.115975 0 0" size="0.04"/>
                  <body name="w2" pos="0.115975 0 0" quat="0.5 0.5 0.5 0.5" gravcomp="1">
                    <inertial pos="0 0 0.05" mass="0.35" diaginertia="0.0004 0.0004 0.0003"/>
                    <joint name="w2" range="-3.059 3.059"/>
                    <geom fromto="0 0 0 0 0 0.11355" size="0.035"/>
                    <body name="hand" pos="0 0 0.11355" gravcomp="1">
                      <inertial pos="0 0 0.012" mass="0.19" diaginertia="0.0003 0.0003 0.0003"/>
                      <!-- gripper base: the only arm part that collides, so a push can use it -->
                      <geom name="palm" type="box" size="0.02 0.065 0.0125" pos="0 0 0.0125"
                            contype="1" conaffinity="1" rgba="0.25 0.25 0.28 1"/>
                      <site name="tcp" pos="0 0 0.08" size="0.004" group="4" rgba="1 0 1 1"/>
                      <body name="finger_l" pos="0 0 0.025" childclass="finger" gravcomp="1">
                        <inertial pos="0 0.004 0.035" mass="0.05" diaginertia="2e-5 2e-5 5e-6"/>
                        <joint name="finger_l" axis="0 1 0"/>
                        <geom name="finger_l" size="0.01 0.004 0.035" pos="0 0.004 0.035"/>
                        <!-- the tactile probe; its contact with an object is the pair set in envs/workcell.py -->
                        <geom name="probe" type="sphere" size="0.005" pos="0 0.004 0.068"/>
                        <site name="pad_l" size="0.011 0.002 0.037" pos="0 0 0.035"/>
                        <site name="probe" type="sphere" size="0.0065" pos="0 0.004 0.068"/>
                        <site name="probe_tip" type="sphere" size="0.002" pos="0 0.004 0.073" group="4"/>
                      </body>
                      <body name="finger_r" pos="0 0 0.025" childclass="finger" gravcomp="1">
                        <inertial pos="0 -0.004 0.035" mass="0.05" diaginertia="2e-5 2e-5 5e-6"/>
                        <joint name="finger_r" axis="0 -1 0"/>
                        <geom name="finger_r" size="0.01 0.004 0.035" pos="0 -0.004 0.035"/>
                        <site name="pad_r" size="0.011 0.002 0.037" pos="0 0 0.035"/>
                      </body>
                    </body>
                  </body>
                </body>
              </body>
            </body>
          </body>
        </body>
      </body>
    </body>
  </worldbody>

  <contact>
    <exclude body1="finger_l" body2="finger_r"/>
    <exclude body1="hand" body2="finger_l"/>
    <exclude body1="hand" body2="finger_r"/>
  </contact>

  <actuator>
    <!-- Joint position servos; forcerange = Baxter's effort limits (Nm). -->
    <position name="s0" joint="s0" class="arm" kp="2000" kv="60" ctrlrange="-1.70168 1.70168" forcerange="-50 50"/>
    <position name="s1" joint="s1" class="arm" kp="3000" kv="90" ctrlrange="-2.147 1.047" forcerange="-100 100"/>
    <position name="e0" joint="e0" class="arm" kp="1500" kv="40" ctrlrange="-3.05418 3.05418" forcerange="-50 50"/>
    <position name="e1" joint="e1" class="arm" kp="1500" kv="40" ctrlrange="-0.05 2.618" forcerange="-50 50"/>
    <position name="w0" joint="w0" class="arm" kp="400" kv="6" ctrlrange="-3.059 3.059" forcerange="-15 15"/>
    <position name="w1" joint="w1" class="arm" kp="400" kv="6" ctrlrange="-1.5708 2.094" forcerange="-15 15"/>
    <position name="w2" joint="w2" class="arm" kp="150" kv="2" ctrlrange="-3.059 3.059" forcerange="-15 15"/>
    <!-- Fingers: position control limited to the gripper's 20 N squeeze. -->
    <position name="finger_l" joint="finger_l" kp="2000" kv="40" ctrllimited="true" ctrlrange="0 0.045" forcelimited="true" forcerange="-20 20"/>
    <position name="finger_r" joint="finger_r" kp="2000" kv="40" ctrllimited="true" ctrlrange="0 0.045" forcelimited="true" forcerange="-20 20"/>
  </actuator>

  <sensor>
    <touch name="pad_l" site="pad_l"/>
    <touch name="pad_r" site="pad_r"/>
    <touch name="probe" site="probe"/>
  </sensor>
</mujoco>
