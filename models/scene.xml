<!--
  A Khepera IV on a flat 4 m x 4 m floor. Stand-alone: `mujoco.MjModel.from_xml_path("scene.xml")`.
  The floor (friction 1.0, condim 3) is the "nominal floor" of models/README.md.
-->
<mujoco model="khepera_iv_scene">
  <include file="khepera_iv.xml"/>

  <statistic center="0 0 0.03" extent="0.6"/>

  <visual>
    <headlight diffuse="0.6 0.6 0.6" ambient="0.3 0.3 0.3" specular="0 0 0"/>
    <global azimuth="120" elevation="-30" offwidth="1280" offheight="720"/>
    <map znear="0.01"/>
    <!-- Cheap off-screen rendering on a CPU (Mesa): no multisampling, no shadows. 4x MSAA and
         one shadowed light took 49 ms per 640x480 frame there, this 8 ms. -->
    <quality offsamples="0"/>
  </visual>

  <asset>
    <texture name="skybox" type="skybox" builtin="gradient" rgb1="0.55 0.7 0.85" rgb2="0.1 0.1 0.15"
             width="256" height="256"/>
    <texture name="floor_grid" type="2d" builtin="checker" mark="edge" rgb1="0.82 0.82 0.8"
             rgb2="0.74 0.74 0.72" markrgb="0.6 0.6 0.6" width="300" height="300"/>
    <material name="floor_grid" texture="floor_grid" texuniform="true" texrepeat="10 10"
              reflectance="0"/>
  </asset>

  <worldbody>
    <light name="sun" pos="0.5 -0.5 3" dir="-0.15 0.15 -1" directional="true"
           diffuse="0.7 0.7 0.7" castshadow="false"/>
    <geom name="floor" type="plane" size="2 2 0.05" material="floor_grid" condim="3"
          friction="1.0 0.005 0.0001"/>
    <camera name="top_camera" pos="0 0.26 1.0" xyaxes="1 0 0 0 1 0" fovy="45"/>
  </worldbody>
</mujoco>
