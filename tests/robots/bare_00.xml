<mujoco><worldbody><body name="box" pos="0 0 1"><geom type="box" size=".1 .1 .1"/>
</body></worldbody></mujoco>