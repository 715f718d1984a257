<!-- The arm on a floor, with lights, cameras and a visual-only target marker. -->
<mujoco model="iiwa14 scene">
  <include file="iiwa14.xml"/>

  <statistic center="0.3 0 0.5" extent="1.2"/>
  <visual>
    <headlight diffuse="0.6 0.6 0.6" ambient="0.3 0.3 0.3" specular="0 0 0"/>
    <global azimuth="140" elevation="-20" offwidth="1280" offheight="960"/>
    <!-- What a frame costs, chosen for offscreen rendering (rgb_array, depth_array), which on a
         machine without a GPU runs on Mesa's llvmpipe (benchmarks/bench_render.py measures it,
         next to the settings before and to Reacher-v5):
         - shadowsize="0": no shadow maps. The top light's shadow pass was the largest cost (a
           480x480 frame 2-4x slower; still 2x with a 1024 map). The light still casts shadows
           wherever a context is made with a shadow map: baselines.watch raises shadowsize (and
           the floor's reflectance, below) for MuJoCo's interactive viewer, which runs on the
           display's GPU.
         - offsamples="0": no multisampling, half the frame time again (llvmpipe rasterises
           every sample; 2 samples cost what 4 do), for slightly jagged edges. The videos of
           baselines.video, which people watch, ask for 4 samples on their env's model (the
           frame time of the scene before, less the shadows and reflection).
         - the floor reflects nothing (no reflectance): the reflection pass cost a further ~1.7x.
         - the offscreen buffer stays 1280x960: it must hold the largest frame asked for (a
           frame beyond it comes out black), and its size costs next to nothing per frame.
         Contact points (mjVIS_CONTACTPOINT, on in the videos of ArmImpedance-v0): a red disc
         of 8 cm radius (0.55 of the mean body size), wider than the 5.5 cm tool plate, so that
         it shows around the tool where it touches. -->
    <quality shadowsize="0" offsamples="0"/>
    <scale contactwidth="0.55" contactheight="0.08"/>
    <rgba contactpoint="1 0.25 0.1 1"/>
  </visual>

  <asset>
    <texture type="skybox" builtin="gradient" rgb1="0.35 0.45 0.6" rgb2="0 0 0" width="512" height="3072"/>
    <texture type="2d" name="groundplane" builtin="checker" mark="edge" rgb1="0.2 0.3 0.4"
             rgb2="0.1 0.2 0.3" markrgb="0.8 0.8 0.8" width="300" height="300"/>
    <material name="groundplane" texture="groundplane" texuniform="true" texrepeat="5 5"/>
  </asset>

  <default>
    <!-- Scene geoms collide with the arm (contype 2, conaffinity 1) -->
    <default class="scene">
      <geom contype="1" conaffinity="2" condim="3"/>
    </default>
  </default>

  <worldbody>
    <light name="top" pos="0 0 3" dir="0 0 -1" directional="true" castshadow="true"/>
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
