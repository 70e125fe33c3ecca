<robot name="rpr">
  <link name="base"/>
  <link name="a"><inertial><origin xyz="0.05 0.01 0.2" rpy="0.1 0.2 0.3"/><mass value="2.5"/>
    <inertia ixx="0.04" ixy="0.001" ixz="-0.002" iyy="0.05" iyz="0.003" izz="0.03"/></inertial></link>
  <link name="b"><inertial><origin xyz="0 0.02 0.1"/><mass value="1.2"/>
    <inertia ixx="0.01" ixy="0" ixz="0" iyy="0.012" iyz="0" izz="0.005"/></inertial></link>
  <link name="c"><inertial><origin xyz="0.03 0 0.05" rpy="0 0.4 0"/><mass value="0.7"/>
    <inertia ixx="0.002" ixy="0.0001" ixz="0" iyy="0.003" iyz="0" izz="0.0025"/></inertial></link>
  <link name="tip"/>
  <joint name="yaw" type="continuous"><parent link="base"/><child link="a"/><origin xyz="0 0 0.3"/>
    <axis xyz="0 0 2"/></joint>
  <joint name="slide" type="prismatic"><parent link="a"/><child link="b"/><origin xyz="0.1 0 0.4" rpy="0.3 0 0"/>
    <axis xyz="0.6 0 0.8"/><limit lower="-0.2" upper="0.3" velocity="0.5" effort="200"/></joint>
  <joint name="wrist" type="revolute"><parent link="b"/><child link="c"/><origin xyz="0 0.1 0.2" rpy="0 0.5 1.0"/>
    <axis xyz="1 1 0"/><limit lower="-2" upper="2" velocity="3" effort="20"/></joint>
  <joint name="tip_joint" type="fixed"><parent link="c"/><child link="tip"/><origin xyz="0.1 0 0"/></joint>
</robot>
