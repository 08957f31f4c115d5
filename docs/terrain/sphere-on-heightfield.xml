<!--
  Minimal reproduction (locoref, issue 44; see docs/terrain.md): a soft sphere of the Go2
  foot's size and contact settings (radius 0.022 m, solimp 0.015 1 0.022, condim 6, elliptic
  cone, impratio 100) over a perfectly flat heightfield (all elevations zero, 5 cm cells).
  Slide joints x and z; the body's y = 0 lies on a grid line.

  1. Static: set qpos = (0.0125, -0.012), i.e. the centre 8 mm above the surface, 14 mm of
     penetration (the mean sinkage of the trotting Go2's feet on a plane), then mj_forward.
     Plane: one contact, normal (0 0 1), depth 14 mm. Heightfield, native CCD: six contacts,
     three with normal (0.84 0 0.54) at 7.2 mm. With the centre 2 mm below the surface
     (qpos z = -0.022; the plane's feet reach 28 mm of penetration at touchdown) every contact
     is horizontal: (1 0 0) three times, (0 1 0) and (0 -1 0) at 22 mm - no vertical support,
     and two opposed side-wall contacts that clamp the sphere. MPR (nativeccd disabled) tilts
     the normals less (n_z >= 0.32) but still by up to 70 degrees.
  2. Dynamic: the keyframe drags the sphere along x at 0.8 m/s (velocity servo, at most 120 N)
     while it lands at 1.5 m/s: the heightfield slows it (0.57 m/s after 1 s vs 0.65 m/s on
     the plane, up to six contacts). In the Go2 the clamp of case 1 stops the trot entirely.
  Swap the floor geom for the commented plane to compare; add <flag nativeccd="disable"/> to
  <option> for MPR. `cargo run --release -p locoref-model --example sphere_on_heightfield`
  prints both cases for all three.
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
