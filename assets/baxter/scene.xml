<!-- The workcell: table (its top is z = 0, the table frame's origin at its centre),
     pedestal, overhead camera, lights. The robot comes from robot.xml; envs adds the object. -->
<mujoco model="pushgrasp_workcell">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="0.002" integrator="implicitfast" cone="pyramidal"/>
  <visual>
    <quality shadowsize="0" offsamples="0"/>
    <global offwidth="640" offheight="640"/>
    <headlight ambient="0.25 0.25 0.25" diffuse="0.3 0.3 0.3" specular="0 0 0"/>
  </visual>
  <include file="robot.xml"/>
  <worldbody>
    <light name="top" pos="0 0 2.0" dir="0 0 -1" directional="true" castshadow="false" diffuse="0.45 0.45 0.45" specular="0.1 0.1 0.1"/>
    <geom name="table" type="box" size="0.45 0.45 0.02" pos="0 0 -0.02" rgba="0.55 0.55 0.52 1"
          friction="0.6 0.005 0.0001" solref="0.004 1"/>
    <geom name="pedestal" type="box" size="0.09 0.09 0.06" pos="-0.62 0 0.04" rgba="0.25 0.25 0.25 1"
          contype="0" conaffinity="0"/>
    <!-- Looks straight down: image right = +x, image up = +y of the table frame. -->
    <camera name="overhead" pos="0 0 1.0" xyaxes="1 0 0 0 1 0" fovy="33.4"/>
  </worldbody>
</mujoco>
