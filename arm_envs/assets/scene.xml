<!-- The arm on a floor, with lights, cameras and a visual-only target marker. -->
<mujoco model="iiwa14 scene">
  <include file="iiwa14.xml"/>

  <statistic center="0.3 0 0.5" extent="1.2"/>
  <visual>
    <headlight diffuse="0.6 0.6 0.6" ambient="0.3 0.3 0.3" specular="0 0 0"/>
    <global azimuth="140" elevation="-20" offwidth="1280" offheight="960"/>
  </visual>

  <asset>
    <texture type="skybox" builtin="gradient" rgb1="0.35 0.45 0.6" rgb2="0 0 0" width="512" height="3072"/>
    <texture type="2d" name="groundplane" builtin="checker" mark="edge" rgb1="0.2 0.3 0.4"
             rgb2="0.1 0.2 0.3" markrgb="0.8 0.8 0.8" width="300" height="300"/>
    <material name="groundplane" texture="groundplane" texuniform="true" texrepeat="5 5" reflectance="0.2"/>
  </asset>

  <default>
    <!-- Scene geoms collide with the arm (contype 2, conaffinity 1) -->
    <default class="scene">
      <geom contype="1" conaffinity="2" condim="3"/>
    </default>
  </default>

  <worldbody>
    <light name="top" pos="0 0 3" dir="0 0 -1" directional="true"/>
    <geom name="floor" class="scene" size="0 0 0.05" type="plane" material="groundplane"/>
    <camera name="front" pos="2.2 0 1.0" xyaxes="0 1 0 -0.3 0 1"/>
    <camera name="side" pos="0.3 -2.2 1.0" xyaxes="1 0 0 0 0.3 1"/>
    <!-- Visual-only target marker (no collision, no mass): moved by the task at reset. -->
    <body name="target" mocap="true" pos="0.5 0 0.5">
      <geom name="target_marker" type="sphere" size="0.025" contype="0" conaffinity="0"
            rgba="0.1 0.9 0.2 0.6" group="2"/>
    </body>
  </worldbody>
</mujoco>
