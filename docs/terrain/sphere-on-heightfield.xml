<!--
  Minimal reproduction (locoref, issue 44): a soft sphere of the Go2 foot's size and contact
  settings (radius 0.022 m, solimp 0.015 1 0.022, condim 6, elliptic cone, impratio 100),
  carrying a quarter of the robot's weight (free to move vertically), dragged along x at
  0.5 m/s by a velocity servo of at most 60 N (more than the 37 N of sliding friction) over a
  perfectly flat heightfield (all elevations zero). Swap the floor geom for the commented plane to compare, or
  add <flag nativeccd="disable"/> to <option> for the MPR path.
  locoref's example `cargo run --release -p locoref-model --example sphere_on_heightfield`
  runs the three cases and prints what happens.
-->
<mujoco model="sphere_on_flat_heightfield">
  <option timestep="0.002" cone="elliptic" impratio="100"/>
  <asset>
    <hfield name="flat" nrow="41" ncol="41" size="1 1 0.000001 0.1"/>
  </asset>
  <worldbody>
    <geom name="floor" type="hfield" hfield="flat" friction="1.0 0.02 0.01"/>
    <!-- <geom name="floor" type="plane" size="0 0 0.05" friction="1.0 0.02 0.01"/> -->
    <body name="foot" pos="-0.5 0 0.02">
      <joint name="x" type="slide" axis="1 0 0"/>
      <joint name="z" type="slide" axis="0 0 1"/>
      <geom name="foot" type="sphere" size="0.022" mass="7.5" priority="1" margin="0.001"
        solimp="0.015 1 0.022" condim="6" friction="1.0 0.02 0.01"/>
    </body>
  </worldbody>
  <actuator>
    <velocity name="drag" joint="x" kv="500" forcerange="-120 120"/>
  </actuator>
  <keyframe>
    <key name="dragged" qpos="0 0" qvel="0.8 -1.5" ctrl="0.8"/>
  </keyframe>
</mujoco>
