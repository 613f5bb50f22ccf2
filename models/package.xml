<?xml version="1.0"?>
<!-- Lets Drake's Parser resolve package://vf_drake/... to this models/ folder. -->
<package format="2">
  <name>vf_drake</name>
  <version>0.1.0</version>
  <description>
    Self-contained robot, tool and phantom models (SDFormat, primitive shapes only) for
    vf_drake, a virtual-fixture library for surgical robots built on Drake.
  </description>
  <maintainer email="vf_drake@example.com">vf_drake developers</maintainer>
  <license>BSD-3-Clause</license>
</package>
