#pragma once
// Small synthetic hands written to disk for tests.
#include <filesystem>
#include <string>

#include "test_support.h"

namespace graspmap::test {

inline constexpr double kL1 = 0.3;
inline constexpr double kL2 = 0.2;

inline const char* kCubeObjText =
    "v -1 -1 -1\nv 1 -1 -1\nv 1 1 -1\nv -1 1 -1\nv -1 -1 1\nv 1 -1 1\nv 1 1 1\nv -1 1 1\n"
    "f 1 4 3\nf 1 3 2\nf 5 6 7\nf 5 7 8\nf 1 2 6\nf 1 6 5\nf 4 8 7\nf 4 7 3\nf 1 5 8\nf 1 8 4\nf 2 3 7\nf 2 7 6\n";

// Planar 2R finger in the palm's xy plane (both axes +z), l1 = 0.3, l2 = 0.2, tip sphere at
// the end. Link l2 carries a package:// mesh (a 2 cm cube: unit cube scaled 0.01).
inline std::string PlanarUrdf() {
  return R"(<?xml version="1.0"?>
<robot name="planar">
  <link name="palm"><collision><geometry><box size="0.1 0.1 0.02"/></geometry></collision></link>
  <link name="l1"><collision><origin xyz="0.15 0 0" rpy="0 1.5707963267948966 0"/><geometry><cylinder radius="0.01" length="0.3"/></geometry></collision></link>
  <link name="l2"><collision><geometry><mesh filename="package://testpkg/meshes/cube.obj" scale="0.01 0.01 0.01"/></geometry></collision></link>
  <link name="tip"><collision><geometry><sphere radius="0.01"/></geometry></collision></link>
  <joint name="j1" type="revolute"><parent link="palm"/><child link="l1"/><axis xyz="0 0 1"/><limit lower="-3" upper="3" effort="2" velocity="1"/></joint>
  <joint name="j2" type="revolute"><parent link="l1"/><child link="l2"/><origin xyz="0.3 0 0"/><axis xyz="0 0 1"/><limit lower="-2.5" upper="2.5" effort="1" velocity="1"/></joint>
  <joint name="jt" type="fixed"><parent link="l2"/><child link="tip"/><origin xyz="0.2 0 0"/></joint>
</robot>
)";
}

inline std::string PlanarSidecar(const std::string& finger_extra = "", const std::string& top_extra = "") {
  return "format = 1\nname = \"planar\"\nurdf = \"planar.urdf\"\npalm_link = \"palm\"\napproach_axis = [1, 0, 0]\npackage_path = [\"pkgs\"]\n" +
         top_extra +
         "\n[[fingers]]\nname = \"f\"\ntip_link = \"tip\"\nsphere_center = [0, 0, 0]\nsphere_radius = 0.01\n"
         "pad_axis = [1, 0, 0]\npad_half_angle_deg = 90\n" + finger_extra;
}

// Writes planar.urdf, planar.toml and the package mesh into dir; returns the sidecar.
inline std::filesystem::path WritePlanarHand(const std::filesystem::path& dir, const std::string& urdf = PlanarUrdf(),
                                             const std::string& sidecar = PlanarSidecar()) {
  WriteFile(dir / "planar.urdf", urdf);
  WriteFile(dir / "planar.toml", sidecar);
  WriteFile(dir / "pkgs" / "testpkg" / "meshes" / "cube.obj", kCubeObjText);
  return dir / "planar.toml";
}

// A chain with continuous, prismatic and nested mimic joints:
// a (continuous z), b (prismatic x), c = 2 a + 0.1 (revolute y), d = 0.5 c (revolute x) = a + 0.05.
inline std::string MixedUrdf() {
  return R"(<?xml version="1.0"?>
<robot name="mixed">
  <link name="palm"/><link name="A"/><link name="B"/><link name="C"/><link name="D"/><link name="tip"/>
  <joint name="a" type="continuous"><parent link="palm"/><child link="A"/><origin xyz="0 0 0.05"/><axis xyz="0 0 1"/><limit effort="1" velocity="1"/></joint>
  <joint name="b" type="prismatic"><parent link="A"/><child link="B"/><origin xyz="0.02 0 0" rpy="0.3 0 0"/><axis xyz="1 0 0"/><limit lower="0" upper="0.1" effort="5" velocity="1"/></joint>
  <joint name="c" type="revolute"><parent link="B"/><child link="C"/><origin xyz="0.05 0 0"/><axis xyz="0 1 0"/><limit lower="-10" upper="10" effort="1" velocity="1"/><mimic joint="a" multiplier="2" offset="0.1"/></joint>
  <joint name="d" type="revolute"><parent link="C"/><child link="D"/><origin xyz="0.04 0.01 0"/><axis xyz="1 0 0"/><limit lower="-10" upper="10" effort="1" velocity="1"/><mimic joint="c" multiplier="0.5"/></joint>
  <joint name="t" type="fixed"><parent link="D"/><child link="tip"/><origin xyz="0 0.03 0.02"/></joint>
</robot>
)";
}

inline std::filesystem::path WriteMixedHand(const std::filesystem::path& dir) {
  WriteFile(dir / "mixed.urdf", MixedUrdf());
  WriteFile(dir / "mixed.toml",
            "format = 1\nname = \"mixed\"\nurdf = \"mixed.urdf\"\npalm_link = \"palm\"\napproach_axis = [0, 0, 1]\n"
            "[[fingers]]\nname = \"f\"\ntip_link = \"tip\"\nsphere_center = [0.01, 0, 0]\nsphere_radius = 0.005\n"
            "pad_axis = [0, 0, 1]\npad_half_angle_deg = 45\n");
  return dir / "mixed.toml";
}

}  // namespace graspmap::test
