<!-- A small planar robot for the tests of lrprl's generic path (any gymnasium MuJoCo env):
     a torso on three root joints and two legs of two links each, four hinge motors. -->
<mujoco model="crawler">
  <compiler angle="degree"/>
  <option timestep="0.01"/>
  <default>
    <joint damping="0.5" armature="0.05" limited="true" range="-60 60"/>
    <geom rgba="0.7 0.6 0.4 1" friction="1 0.1 0.1"/>
    <motor ctrlrange="-1 1" gear="20"/>
  </default>
  <worldbody>
    <geom name="floor" type="plane" size="20 2 0.1" rgba="0.8 0.9 0.8 1"/>
    <body name="torso" pos="0 0 0.35">
      <joint name="slider_x" type="slide" axis="1 0 0" limited="false" damping="0"/>
      <joint name="slider_z" type="slide" axis="0 0 1" limited="false" damping="0"/>
      <joint name="pitch" type="hinge" axis="0 1 0" limited="false" damping="0"/>
      <geom type="capsule" fromto="-0.3 0 0 0.3 0 0" size="0.06"/>
      <body name="front_thigh" pos="0.3 0 0">
        <joint name="front_hip" type="hinge" axis="0 1 0"/>
        <geom type="capsule" fromto="0 0 0 0 0 -0.18" size="0.04"/>
        <body name="front_shin" pos="0 0 -0.18">
          <joint name="front_knee" type="hinge" axis="0 1 0"/>
          <geom type="capsule" fromto="0 0 0 0.08 0 -0.12" size="0.035"/>
        </body>
      </body>
      <body name="back_thigh" pos="-0.3 0 0">
        <joint name="back_hip" type="hinge" axis="0 1 0"/>
        <geom type="capsule" fromto="0 0 0 0 0 -0.18" size="0.04"/>
        <body name="back_shin" pos="0 0 -0.18">
          <joint name="back_knee" type="hinge" axis="0 1 0"/>
          <geom type="capsule" fromto="0 0 0 -0.08 0 -0.12" size="0.035"/>
        </body>
      </body>
    </body>
  </worldbody>
  <actuator>
    <motor joint="front_hip"/>
    <motor joint="front_knee"/>
    <motor joint="back_hip"/>
    <motor joint="back_knee"/>
  </actuator>
</mujoco>
