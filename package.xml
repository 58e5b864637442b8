<?xml version="1.0"?>
<package format="3">
  <name>slungload</name>
  <version>0.1.0</version>
  <description>Controller library (model, LQR, iLQR) for two quadrotors carrying a cable-suspended point-mass payload.</description>
  <maintainer email="dev@slungload.invalid">slungload developers</maintainer>
  <license>BSD-3-Clause</license>
  <buildtool_depend>cmake</buildtool_depend>
  <depend>eigen</depend>
  <build_depend>libsundials-dev</build_depend>
  <build_depend>coinor-libipopt-dev</build_depend>
  <test_depend>gtest</test_depend>
  <export>
    <build_type>cmake</build_type>
  </export>
</package>
