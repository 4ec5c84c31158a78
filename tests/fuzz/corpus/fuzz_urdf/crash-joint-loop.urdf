<?xml version="1.0"?>
<robot name="c">
<link name="palm"/>
<link name="l0"/>
<link name="l1"/>
<link name="l2"/>
<link name="l3"/>
<link name="l4"/>
<link name="l5"/>
<joint name="j0" type="revolute"><parent link="palm"/><child link="l0"/><axis xyz="0 0 1"/><limit lower="-1" upper="1" effort="1" velocity="1"/></joint>
<joint name="j1" type="revolute"><parent link="l0"/><child link="l1"/><axis xyz="0 0 1"/><limit lower="-1" upper="1" effort="1" velocity="1"/><mimic joint="j0" multiplier="1e200"/></joint>
<joint name="j2" type="revolute"><parent link="l1"/><child link="l2"/><axis xyz="0 0 1"/><limit lower="-1" upper="1" effort="1" velocity="1"/><mimic joint="j1" multiplier="1e200"/></joint>
<joint name="j3" type="revolute"><parent link="l4"/><child link="l3"/><axis xyz="0 0 1"/><limit lower="-1" upper="1" effort="1" velocity="1"/><mimic joint="j2" multiplier="1e200"/></joint>
<joint name="j4" type="revolute"><parent link="l3"/><child link="l4"/><axis xyz="0 0 1"/><limit lower="-1" upper="1" effort="1" velocity="1"/><mimic joint="j3" multiplier="1e200"/></joint>
<joint name="j5" type="revolute"><parent link="l4"/><child link="l5"/><axis xyz="0 0 1"/><limit lower="-1" upper="1" effort="1" velocity="1"/><mimic joint="j4" multiplier="1e200"/></joint>
</robot>
